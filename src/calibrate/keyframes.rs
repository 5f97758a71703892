//! Camera key frames along the visual-odometry chains, shared by the trajectory fusion and the
//! sliding window.
//!
//! Key frames are taken at least `interval_s` apart along each unbroken VO chain; a chain breaks
//! at a camera pose that is not usable (outside the LiDAR trajectory), at a step longer than
//! `max_gap_s`, and where the VO segment changes (relocalization into a new map). The first
//! usable pose after a break always starts a new chain, and no VO factor joins key frames
//! across a break (`linked` is false there).

/// The key frames and their VO links.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct KeyFrames {
    /// Index into the camera trajectory of each key frame.
    pub source: Vec<usize>,
    /// `linked[k]`: a VO factor joins key frames `k` and `k + 1` (every camera step between them
    /// in one VO segment and no longer than `max_gap_s`).
    pub linked: Vec<bool>,
}

/// Key frames of the camera poses at `stamps` (seconds, increasing) with VO `segments` (one per
/// pose); `usable(i)` says whether pose `i` may be used.
pub(super) fn select_keyframes(
    stamps: &[f64],
    segments: &[usize],
    usable: impl Fn(usize) -> bool,
    interval_s: f64,
    max_gap_s: f64,
) -> KeyFrames {
    let mut source: Vec<usize> = Vec::new();
    let mut linked: Vec<bool> = Vec::new();
    // Whether the chain since the last key frame is unbroken (same segment, no gap, usable).
    let mut chain_ok = false;
    for (i, &tau) in stamps.iter().enumerate() {
        if !usable(i) {
            chain_ok = false;
            continue;
        }
        let step_ok = i > 0 && segments[i] == segments[i - 1] && tau - stamps[i - 1] <= max_gap_s;
        chain_ok = chain_ok && step_ok;
        let take = match source.last() {
            None => true,
            Some(&last) => !chain_ok || tau - stamps[last] >= interval_s - 1e-9,
        };
        if take {
            if !source.is_empty() {
                linked.push(chain_ok);
            }
            source.push(i);
            chain_ok = true;
        }
    }
    KeyFrames { source, linked }
}

#[cfg(test)]
mod tests {
    use super::select_keyframes;

    #[test]
    fn keyframes_are_spaced_and_chains_break_at_gaps_segments_and_unusable_poses() {
        // 30 Hz poses over 1 s, a 0.8 s gap, then a new segment.
        let mut stamps: Vec<f64> = (0..30).map(|i| i as f64 / 30.0).collect();
        stamps.extend((0..30).map(|i| 1.8 + i as f64 / 30.0));
        let segments: Vec<usize> = (0..60).map(|i| usize::from(i >= 45)).collect();
        let k = select_keyframes(&stamps, &segments, |i| i != 10, 0.2, 0.5);
        // Spacing along a chain.
        for (w, &l) in k.source.windows(2).zip(&k.linked) {
            if l {
                assert!(stamps[w[1]] - stamps[w[0]] >= 0.2 - 1e-9);
            }
        }
        // Pose 10 is skipped and pose 11 starts a new chain; the gap and the segment change
        // are not linked.
        assert!(!k.source.contains(&10));
        let at = |i: usize| k.source.iter().position(|&s| s == i).expect("key frame");
        assert!(!k.linked[at(11) - 1]);
        assert!(!k.linked[at(30) - 1]);
        assert!(!k.linked[at(45) - 1]);
        assert_eq!(k.linked.iter().filter(|l| !**l).count(), 3);
    }
}
