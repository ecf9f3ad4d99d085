//! A mission's samples as CSV, read a page at a time so that a mission of
//! any size streams in bounded memory.

use std::sync::Arc;

use super::{MAX_SAMPLE_PAGE, SamplePage, Service, ServiceError};
use crate::domain::MissionId;
use crate::samples::csv::{CSV_HEADER, write_rows};

/// The CSV text of a mission's samples after a cursor, in chunks of up to
/// [`MAX_SAMPLE_PAGE`] rows; the first chunk starts with the header. Each
/// chunk after the first reads the store, so iterate it off the async
/// runtime.
pub struct SamplesCsv {
    service: Arc<Service>,
    id: MissionId,
    page: Option<Result<SamplePage, ServiceError>>,
    header: bool,
}

impl Service {
    /// The mission's samples after `after` as CSV chunks. The first page is
    /// read here, so an unknown mission is an error before any text.
    pub fn mission_samples_csv(
        self: &Arc<Self>,
        id: &MissionId,
        after: Option<u64>,
    ) -> Result<SamplesCsv, ServiceError> {
        let first = self.mission_samples_page(id, after, Some(MAX_SAMPLE_PAGE))?;
        Ok(SamplesCsv {
            service: Arc::clone(self),
            id: id.clone(),
            page: Some(Ok(first)),
            header: true,
        })
    }
}

impl Iterator for SamplesCsv {
    type Item = Result<String, ServiceError>;

    fn next(&mut self) -> Option<Self::Item> {
        let page = match self.page.take()? {
            Ok(page) => page,
            Err(e) => return Some(Err(e)),
        };
        let mut text = if std::mem::take(&mut self.header) {
            String::from(CSV_HEADER)
        } else {
            String::new()
        };
        text.push_str(&write_rows(&page.samples));
        // A failed read of the next page ends the text after these rows.
        self.page = page.next.map(|next| {
            self.service
                .mission_samples_page(&self.id, Some(next), Some(MAX_SAMPLE_PAGE))
        });
        Some(Ok(text))
    }
}
