//! The conformance case on maps.

use super::Backend;
use crate::domain::MapName;
use crate::domain::terrain_map::{MapDraft, TerrainLayerDraft, TerrainMap};
use crate::store::Store;

/// A 3 x 4 map, half gravel and half the mission's surface in its last
/// column.
pub(crate) fn map(name: &str, lift: f64) -> TerrainMap {
    let gravel = |c: usize| if c == 3 { 0.5 } else { 1.0 };
    MapDraft {
        description: Some("a small test map".into()),
        origin_x: -10.0,
        origin_y: 20.0,
        cell_size_m: 2.5,
        elevation_m: (0..3)
            .map(|r| (0..4).map(|c| lift + (r * 4 + c) as f64 * 0.1).collect())
            .collect(),
        terrain: vec![
            TerrainLayerDraft {
                domain: Some("gravel".into()),
                probability: vec![(0..4).map(gravel).collect(); 3],
            },
            TerrainLayerDraft {
                domain: None,
                probability: vec![(0..4).map(|c| 1.0 - gravel(c)).collect(); 3],
            },
        ],
    }
    .parse(MapName::parse("name", name).unwrap())
    .unwrap()
}

/// A map reads back as it was written, across a reopen; a second write
/// replaces it; names list in order; a deleted map is gone.
pub(crate) fn maps_read_back_exactly_are_replaced_listed_and_deleted<B: Backend>() {
    let place = B::fresh("maps");
    {
        let store = place.open().unwrap();
        assert_eq!(store.map("rim").unwrap(), None);
        store.put_map(&map("rim", 0.0)).unwrap();
        store.put_map(&map("basin", 1.0)).unwrap();
        store.put_map(&map("rim", 7.25)).unwrap();
        store.flush().unwrap();
    }
    let store = place.open().unwrap();
    assert_eq!(store.map("rim").unwrap(), Some(map("rim", 7.25)));
    assert_eq!(store.map_names().unwrap(), ["basin", "rim"]);
    assert!(store.delete_map("basin").unwrap());
    assert!(!store.delete_map("basin").unwrap());
    assert_eq!(store.map("basin").unwrap(), None);
    assert_eq!(store.map_names().unwrap(), ["rim"]);
}
