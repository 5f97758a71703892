//! Stand-in for the rosbag2 sqlite3 (`.db3`) reader when `rigcal-io` is built without its `db3`
//! feature: opening a `.db3` bag fails with an error that names the feature; nothing else of a
//! bag changes.

#![allow(dead_code)]

use super::{RawMessage, TopicInfo};
use crate::error::ReadError;
use std::collections::BTreeSet;
use std::convert::Infallible;
use std::path::Path;

/// Never made: [`SqliteBag::open`] always fails without the `db3` feature.
pub(crate) struct SqliteBag {
    /// Topics in id order, with counts.
    pub topics: Vec<TopicInfo>,
    /// First / last timestamp (ns).
    pub time_span: Option<(u64, u64)>,
    /// Number of messages.
    pub message_count: u64,
    /// File size in bytes.
    pub size: u64,
    never: Infallible,
}

impl SqliteBag {
    /// Fails: `.db3` bags need the `db3` feature.
    pub(crate) fn open(path: &Path) -> Result<Self, ReadError> {
        Err(ReadError::in_file(
            path,
            "sqlite3 (.db3) bags need rigcal-io's `db3` cargo feature, which this build does not have",
        ))
    }

    /// Unreachable: no `SqliteBag` exists.
    pub(crate) fn batches<'a>(
        &'a self,
        _topics: &BTreeSet<usize>,
        _start: u64,
        _end: u64,
    ) -> Box<dyn Iterator<Item = Result<Vec<RawMessage>, ReadError>> + 'a> {
        match self.never {}
    }
}
