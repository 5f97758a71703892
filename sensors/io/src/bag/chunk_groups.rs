//! Chunks read together: an indexed reader (MCAP, ROS 1) reads one chunk at a time, except
//! where the log-time ranges of consecutive chunks (in index order) overlap; those are read as
//! one group and their messages merged by log time.

use std::iter::Peekable;
use std::vec::IntoIter;

/// The next group of `chunks`: the first left and every following one whose log-time range
/// (`range`: start, end) starts before the group's end so far. `None` when none is left.
pub(crate) fn next_overlapping_group<'a, T>(
    chunks: &mut Peekable<IntoIter<&'a T>>,
    range: impl Fn(&T) -> (u64, u64),
) -> Option<Vec<&'a T>> {
    let first = chunks.next()?;
    let mut group = vec![first];
    let mut group_end = range(first).1;
    while let Some(next) = chunks.next_if(|c| range(c).0 < group_end) {
        group_end = group_end.max(range(next).1);
        group.push(next);
    }
    Some(group)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlapping_chunks_form_one_group_and_disjoint_ones_their_own() {
        let chunks = [(0u64, 10u64), (5, 20), (15, 30), (30, 40), (41, 50), (45, 46)];
        let mut it = chunks.iter().collect::<Vec<_>>().into_iter().peekable();
        let mut groups = Vec::new();
        while let Some(g) = next_overlapping_group(&mut it, |c| *c) {
            groups.push(g.len());
        }
        // (30, 40) starts at the previous group's end: no overlap.
        assert_eq!(groups, vec![3, 1, 2]);
    }
}
