//! Options shared by the trajectory readers.

use super::csv::CsvOptions;
use super::text::DuplicateStamps;

/// How the trajectory readers treat the less common cases. The default is strict: repeated
/// stamps are errors, KITTI poses need a times file, CSV stamps are seconds unless the column
/// name says otherwise, the CSV delimiter is detected from the header.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ReadOptions {
    /// What to do with two consecutive equal stamps.
    pub duplicate_stamps: DuplicateStamps,
    /// Options of the generic CSV reader.
    pub csv: CsvOptions,
    /// KITTI without a times file: when `Some(period)`, pose `k` gets stamp `k · period`
    /// seconds; when `None` (default), a missing times file is an error.
    pub kitti_period: Option<f64>,
}
