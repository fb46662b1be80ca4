//! Batches of samples as candle tensors. Neighbours are packed (all egos' neighbours in one
//! list, no padding to a maximum); pooling gathers them per ego through an index that points
//! at a zero row where an ego has fewer neighbours than the batch's largest count.

use candle_core::{Device, Result, Tensor};

use super::samples::SampleSet;

/// One batch of samples.
#[derive(Debug, Clone)]
pub struct Batch {
    /// (B, H, 3) ego histories.
    pub ego_history: Tensor,
    /// (N, H, 3) neighbour histories of all egos.
    pub neighbour_history: Tensor,
    /// (N, 3) neighbour poses at t relative to their ego.
    pub neighbour_pose: Tensor,
    /// (B * K) indices into the N neighbours plus one zero row (index N), K = the batch's
    /// largest neighbour count.
    pub pool_index: Tensor,
    /// K.
    pub max_neighbours: usize,
    /// (B) each ego's neighbour count: ego b's neighbours are the next `neighbour_counts[b]`
    /// rows of `neighbour_history` after those of egos 0..b.
    pub neighbour_counts: Vec<usize>,
    /// (B, F, 3) futures.
    pub future: Tensor,
    /// (B, F) future masks.
    pub future_mask: Tensor,
    /// (B,) location class indices.
    pub location: Tensor,
    /// (B,) acceleration class indices.
    pub acceleration: Tensor,
    /// The sample indices of the batch.
    pub indices: Vec<usize>,
}

/// Cuts the samples `indices` of `set` into a batch on `device`.
pub fn make_batch(set: &SampleSet, indices: &[usize], device: &Device) -> Result<Batch> {
    let (h, f) = (set.history_steps, set.future_steps);
    let b = indices.len();
    let mut ego = Vec::with_capacity(b * h * 3);
    let mut future = Vec::with_capacity(b * f * 3);
    let mut mask = Vec::with_capacity(b * f);
    let mut nbr = Vec::new();
    let mut pose = Vec::new();
    let mut counts = Vec::with_capacity(b);
    for &i in indices {
        ego.extend_from_slice(&set.ego_history[i * h * 3..(i + 1) * h * 3]);
        future.extend_from_slice(&set.future[i * f * 3..(i + 1) * f * 3]);
        mask.extend_from_slice(&set.future_mask[i * f..(i + 1) * f]);
        let range = set.neighbours(i);
        nbr.extend_from_slice(&set.neighbour_history[range.start * h * 3..range.end * h * 3]);
        pose.extend_from_slice(&set.neighbour_pose[range.start * 3..range.end * 3]);
        counts.push(range.len());
    }
    let n: usize = counts.iter().sum();
    let k = counts.iter().copied().max().unwrap_or(0).max(1);
    let mut pool_index = Vec::with_capacity(b * k);
    let mut start = 0;
    for &count in &counts {
        for slot in 0..k {
            pool_index.push(if slot < count {
                (start + slot) as u32
            } else {
                n as u32
            });
        }
        start += count;
    }
    let location: Vec<u32> = indices
        .iter()
        .map(|&i| u32::from(set.location[i]))
        .collect();
    let acceleration: Vec<u32> = indices
        .iter()
        .map(|&i| u32::from(set.acceleration[i]))
        .collect();
    Ok(Batch {
        ego_history: Tensor::from_vec(ego, (b, h, 3), device)?,
        neighbour_history: Tensor::from_vec(nbr, (n, h, 3), device)?,
        neighbour_pose: Tensor::from_vec(pose, (n, 3), device)?,
        pool_index: Tensor::from_vec(pool_index, b * k, device)?,
        max_neighbours: k,
        neighbour_counts: counts,
        future: Tensor::from_vec(future, (b, f, 3), device)?,
        future_mask: Tensor::from_vec(mask, (b, f), device)?,
        location: Tensor::from_vec(location, b, device)?,
        acceleration: Tensor::from_vec(acceleration, b, device)?,
        indices: indices.to_vec(),
    })
}
