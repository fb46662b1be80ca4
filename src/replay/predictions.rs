//! A replay window's samples and their predictions, made batch by batch as the walk through
//! the window reaches them.

use super::{ReplayError, TrackLabels};
use crate::dataset::SampleSet;
use crate::model::{ModelError, Prediction, Predictor};
use crate::round::Recording;
use crate::site::Site;

/// Kept samples predicted in one batch.
const PREDICTION_BATCH: usize = 256;

/// A window's samples and the predictions of those the options keep, frame by frame. The
/// batches are predicted as the walk through the window reaches them and dropped once it has
/// passed them ([`WindowPredictions::advance`]), so that the predictions held are those of a
/// batch or two, not the window's (a busy 30 s window has about 2,000 samples of 17 KB each).
pub(crate) struct WindowPredictions<'p> {
    /// The window's samples.
    pub set: SampleSet,
    /// The kept samples, ordered by (frame, track id).
    pub kept: Vec<usize>,
    predictors: &'p [&'p Predictor],
    /// Every predictor's predictions of batch n (kept samples n * PREDICTION_BATCH ..), while
    /// they are held.
    batches: Vec<Option<Vec<Prediction>>>,
}

impl WindowPredictions<'_> {
    /// Predicts, by every model, the batches that hold kept samples `range` and are not
    /// predicted yet, and drops the batches before them: the walk goes forward.
    pub(crate) fn advance(&mut self, range: std::ops::Range<usize>) -> Result<(), ReplayError> {
        if range.is_empty() {
            return Ok(());
        }
        let (first, last) = (
            range.start / PREDICTION_BATCH,
            (range.end - 1) / PREDICTION_BATCH,
        );
        for held in &mut self.batches[..first] {
            *held = None;
        }
        let device = self.predictors[0].device();
        for n in first..=last {
            if self.batches[n].is_some() {
                continue;
            }
            let samples =
                &self.kept[n * PREDICTION_BATCH..((n + 1) * PREDICTION_BATCH).min(self.kept.len())];
            let batch =
                crate::dataset::make_batch(&self.set, samples, device).map_err(ModelError::from)?;
            let predicted = self
                .predictors
                .iter()
                .map(|predictor| predictor.predict(&batch))
                .collect::<Result<Vec<_>, _>>()?;
            self.batches[n] = Some(predicted);
        }
        Ok(())
    }

    /// Model `m`'s prediction of kept sample `k` (its batch, and its index in the batch),
    /// once [`Self::advance`] has reached it.
    pub(crate) fn of(&self, m: usize, k: usize) -> (&Prediction, usize) {
        let held = self.batches[k / PREDICTION_BATCH]
            .as_ref()
            .expect("WindowPredictions::advance predicts a batch before it is read");
        (&held[m], k % PREDICTION_BATCH)
    }

    /// Every kept sample, batch by batch, for a walk that reads them in order.
    pub(crate) fn batch_ranges(&self) -> impl Iterator<Item = std::ops::Range<usize>> + use<> {
        let n = self.kept.len();
        (0..n)
            .step_by(PREDICTION_BATCH)
            .map(move |a| a..(a + PREDICTION_BATCH).min(n))
    }
}

/// The samples of `recording` at frames w0..=w1 that `keep` accepts, to be predicted by each
/// of `predictors` (which share the method's sample conventions; the samples are made once,
/// with the first one's).
pub(crate) fn predict_window<'p>(
    predictors: &'p [&'p Predictor],
    labels: &TrackLabels,
    site: &Site,
    recording: &Recording,
    (w0, w1): (u32, u32),
    keep: &dyn Fn(&crate::dataset::SampleMeta) -> bool,
) -> Result<WindowPredictions<'p>, ReplayError> {
    let Some(first) = predictors.first() else {
        return Err(ReplayError::Options("no model to predict with".to_string()));
    };
    let set = labels.samples(recording, site, &first.config.method);
    let mut kept: Vec<usize> = (0..set.len())
        .filter(|&i| {
            let m = &set.meta[i];
            m.frame >= w0 && m.frame <= w1 && keep(m)
        })
        .collect();
    // Samples come track by track; drawing goes frame by frame.
    kept.sort_by_key(|&i| (set.meta[i].frame, set.meta[i].track_id));
    let batches = (0..kept.len().div_ceil(PREDICTION_BATCH))
        .map(|_| None)
        .collect();
    Ok(WindowPredictions {
        set,
        kept,
        predictors,
        batches,
    })
}
