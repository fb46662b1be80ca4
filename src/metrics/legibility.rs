//! How legible a driver's intention is (issue 20): for a vehicle in a ring sector at an exit,
//! the location head's accuracy against the time left before the vehicle leaves the sector,
//! into the exit lane or on round: the boundary where routes part. There the location class
//! (the next zone's) is the choice between leaving and going on; elsewhere it is the next
//! sector, known from the route so far. A realistic simulator, like real traffic, should
//! not make the choice obvious long before the boundary.

use serde::Serialize;

/// Upper edges of the lead-time bins in s (the last bin is open).
pub const LEAD_EDGES_S: [f64; 5] = [0.5, 1.0, 1.5, 2.0, 3.0];

/// One bin of lead times.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LegibilityBin {
    /// Lower edge of the bin in s.
    pub from_s: f64,
    /// Upper edge in s (None: open).
    pub to_s: Option<f64>,
    /// Samples in the bin.
    pub samples: usize,
    /// Share of them whose most probable location class was the true one.
    pub location_accuracy: f64,
}

/// The location head's accuracy per bin of time before the route's parting.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Legibility {
    hits: [usize; LEAD_EDGES_S.len() + 1],
    samples: [usize; LEAD_EDGES_S.len() + 1],
}

impl Legibility {
    /// Adds a sample `lead_s` seconds before it leaves its exit sector (NaN: none; left
    /// out) whose location head was `right` or not.
    pub fn add(&mut self, lead_s: f64, right: bool) {
        if !lead_s.is_finite() || lead_s < 0.0 {
            return;
        }
        let bin = LEAD_EDGES_S
            .iter()
            .position(|&edge| lead_s < edge)
            .unwrap_or(LEAD_EDGES_S.len());
        self.samples[bin] += 1;
        self.hits[bin] += usize::from(right);
    }

    /// Whether no sample was added.
    pub fn is_empty(&self) -> bool {
        self.samples.iter().all(|&n| n == 0)
    }

    /// The bins, in order of lead time.
    pub fn bins(&self) -> Vec<LegibilityBin> {
        (0..self.samples.len())
            .map(|bin| LegibilityBin {
                from_s: if bin == 0 { 0.0 } else { LEAD_EDGES_S[bin - 1] },
                to_s: LEAD_EDGES_S.get(bin).copied(),
                samples: self.samples[bin],
                location_accuracy: if self.samples[bin] > 0 {
                    self.hits[bin] as f64 / self.samples[bin] as f64
                } else {
                    f64::NAN
                },
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_fall_into_their_lead_bins() {
        let mut legibility = Legibility::default();
        legibility.add(0.1, true);
        legibility.add(0.4, false);
        legibility.add(1.7, true);
        legibility.add(10.0, true);
        legibility.add(f64::NAN, false);
        let bins = legibility.bins();
        assert_eq!(bins.len(), 6);
        assert_eq!((bins[0].samples, bins[0].location_accuracy), (2, 0.5));
        assert_eq!(
            (bins[3].from_s, bins[3].to_s, bins[3].samples),
            (1.5, Some(2.0), 1)
        );
        assert_eq!((bins[5].to_s, bins[5].samples), (None, 1));
        assert!(bins[1].location_accuracy.is_nan());
    }
}
