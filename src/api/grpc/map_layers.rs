//! `Missions.GetMapLayer`: a layer query into the domain's draft (parsed
//! as REST parses its query string) and the service's answer back.

use std::sync::Arc;

use tonic::{Response, Status};

use crate::api::blocking;
use crate::api::grpc_proto::v1 as pb;
use crate::api::parse;
use crate::domain::map_layer::LayerDraft;
use crate::service::layer_views::LayerAnswer;
use crate::service::{Service, ServiceError};

/// `GetMapLayer`.
pub(super) async fn map_layer(
    service: &Arc<Service>,
    r: pb::MapLayerRequest,
) -> Result<Response<pb::MapLayerReply>, Status> {
    let id = parse::mission_id(&r.mission_id)?;
    let name = parse::map_name(&r.map)?;
    let query = LayerDraft {
        map: name.to_string(),
        layer: r.layer,
        heading: r.heading,
        y_threshold: r.y_threshold,
        speed_m_s: r.speed_m_s,
        noise: r.noise,
        format: r.format,
        row: r.row,
        col: r.col,
        rows: r.rows,
        cols: r.cols,
    }
    .parse()
    .map_err(ServiceError::from)?;
    let (map, layer) = (query.map.to_string(), query.layer);
    let reply = match blocking(service, move |s| s.map_layer_answer(&id, &query)).await? {
        LayerAnswer::Json(v) => pb::MapLayerReply {
            map: v.map.to_string(),
            layer: v.layer.into(),
            unit: v.unit.into(),
            heading: v.heading.map(|h| h as u64),
            row: v.row as u64,
            col: v.col as u64,
            rows: v.rows as u64,
            cols: v.cols as u64,
            origin_x: v.origin_x,
            origin_y: v.origin_y,
            cell_size_m: v.cell_size_m,
            min: v.min.map(f64::from),
            max: v.max.map(f64::from),
            values: v
                .values
                .iter()
                .flatten()
                .map(|x| x.map_or(f64::NAN, f64::from))
                .collect(),
            models: v.models.iter().map(super::routes::models).collect(),
            image: Vec::new(),
            media_type: "application/json".into(),
        },
        LayerAnswer::Image { media_type, bytes } => pb::MapLayerReply {
            map,
            layer: layer.name().into(),
            unit: layer.unit().into(),
            image: bytes,
            media_type: media_type.into(),
            ..Default::default()
        },
    };
    Ok(Response::new(reply))
}
