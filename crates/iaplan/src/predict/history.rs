//! Bounded per-vehicle observation histories: a ring buffer of the newest samples of each id,
//! pruned to a time window, and dropped when the id has not been seen for a while.
//!
//! Memory: each track holds at most `max_points` samples of [`Sample`] (72 bytes), allocated
//! once when the track is created; buffers of dropped tracks are kept for reuse (at most
//! [`SPARE_BUFFERS`] of them). The number of tracks is the number of distinct ids observed
//! within the forget time, so steady-state traffic allocates nothing per observation.

use std::collections::{HashMap, VecDeque};

use crate::scene::ObservedVehicle;

/// Buffers of forgotten tracks kept for reuse.
pub const SPARE_BUFFERS: usize = 64;

/// One accepted observation of a vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Observation time \[s\].
    pub t: f64,
    /// Rectangle centre x \[m\].
    pub x: f64,
    /// Rectangle centre y \[m\].
    pub y: f64,
    /// Heading \[rad\].
    pub heading: f64,
    /// Speed along the heading \[m/s\].
    pub speed: f64,
    /// Length \[m\].
    pub length: f64,
    /// Width \[m\].
    pub width: f64,
}

impl Sample {
    /// The observation as a sample at `t`, or `None` when any of its numbers is not finite or
    /// its size is negative (such a sample is skipped; the vehicle's older samples are kept).
    pub fn new(t: f64, v: &ObservedVehicle) -> Option<Self> {
        let s = Self {
            t,
            x: v.x,
            y: v.y,
            heading: v.heading,
            speed: v.speed,
            length: v.length,
            width: v.width,
        };
        let finite = [s.t, s.x, s.y, s.heading, s.speed, s.length, s.width]
            .iter()
            .all(|a| a.is_finite());
        (finite && s.length >= 0.0 && s.width >= 0.0).then_some(s)
    }

    /// The sample as an observed vehicle with identifier `id`.
    pub fn vehicle(&self, id: u64) -> ObservedVehicle {
        ObservedVehicle {
            id,
            x: self.x,
            y: self.y,
            heading: self.heading,
            speed: self.speed,
            length: self.length,
            width: self.width,
        }
    }
}

/// The samples of one id, oldest first, all within the window of the newest.
#[derive(Debug, Clone, Default)]
pub struct Track {
    samples: VecDeque<Sample>,
    /// Index of the last `observe` call that listed this id (duplicate ids in one call).
    seen_in: u64,
}

impl Track {
    /// Samples, oldest first.
    pub fn samples(&self) -> &VecDeque<Sample> {
        &self.samples
    }

    /// The newest sample.
    pub fn last(&self) -> Option<&Sample> {
        self.samples.back()
    }
}

/// The tracks of all ids seen within the forget time.
#[derive(Debug, Clone)]
pub struct History {
    tracks: HashMap<u64, Track>,
    spare: Vec<VecDeque<Sample>>,
    /// Ids of the last call, in its order, each once.
    last_ids: Vec<u64>,
    /// Ids with a track that the last call did not list, ascending.
    unseen: Vec<u64>,
    last_t: Option<f64>,
    calls: u64,
    window: f64,
    max_points: usize,
    forget: f64,
}

impl History {
    /// Empty history keeping, per id, the samples of the last `window` seconds (at most
    /// `max_points ≥ 1` of them), and forgetting ids unseen for more than `forget` seconds.
    pub fn new(window: f64, max_points: usize, forget: f64) -> Self {
        Self {
            tracks: HashMap::new(),
            spare: Vec::new(),
            last_ids: Vec::new(),
            unseen: Vec::new(),
            last_t: None,
            calls: 0,
            window,
            max_points: max_points.max(1),
            forget,
        }
    }

    /// Forgets everything (buffers are kept for reuse).
    pub fn reset(&mut self) {
        for (_, tr) in self.tracks.drain() {
            if self.spare.len() < SPARE_BUFFERS {
                let mut b = tr.samples;
                b.clear();
                self.spare.push(b);
            }
        }
        self.last_ids.clear();
        self.unseen.clear();
        self.last_t = None;
    }

    /// Time of the last call, if any.
    pub fn last_t(&self) -> Option<f64> {
        self.last_t
    }

    /// Ids of the last call, in its order (a repeated id listed once).
    pub fn last_ids(&self) -> &[u64] {
        &self.last_ids
    }

    /// Ids that have a track (seen within the forget time) but were not listed by the last
    /// call, ascending.
    pub fn unseen_ids(&self) -> &[u64] {
        &self.unseen
    }

    /// The track of `id`, if it has one.
    pub fn track(&self, id: u64) -> Option<&Track> {
        self.tracks.get(&id)
    }

    /// Number of tracks held.
    pub fn len(&self) -> usize {
        self.tracks.len()
    }

    /// Whether no track is held.
    pub fn is_empty(&self) -> bool {
        self.tracks.is_empty()
    }

    /// Total number of samples held over all tracks.
    pub fn sample_count(&self) -> usize {
        self.tracks.values().map(|t| t.samples.len()).sum()
    }

    /// Records the vehicles observed at `t`. A `t` that is not finite, or not after the last
    /// call's, resets first (a non-finite `t` then records nothing). A repeated id within one
    /// call keeps its first entry.
    pub fn observe(&mut self, t: f64, vehicles: &[ObservedVehicle]) {
        if !t.is_finite() {
            self.reset();
            return;
        }
        if self.last_t.is_some_and(|lt| t <= lt) {
            self.reset();
        }
        self.last_t = Some(t);
        self.calls += 1;
        let (forget, spare) = (self.forget, &mut self.spare);
        self.tracks.retain(|_, tr| {
            let keep = tr.samples.back().is_some_and(|s| t - s.t <= forget);
            if !keep && spare.len() < SPARE_BUFFERS {
                let mut b = std::mem::take(&mut tr.samples);
                b.clear();
                spare.push(b);
            }
            keep
        });
        self.last_ids.clear();
        for v in vehicles {
            let sample = Sample::new(t, v);
            let tr = match self.tracks.get_mut(&v.id) {
                Some(tr) => tr,
                None => {
                    if self.last_ids.contains(&v.id) {
                        continue;
                    }
                    if sample.is_none() {
                        // Nothing usable and nothing known: listed, predicted by nobody.
                        self.last_ids.push(v.id);
                        continue;
                    }
                    let samples = self
                        .spare
                        .pop()
                        .unwrap_or_else(|| VecDeque::with_capacity(self.max_points));
                    self.tracks.entry(v.id).or_insert(Track {
                        samples,
                        seen_in: 0,
                    })
                }
            };
            if tr.seen_in == self.calls {
                continue;
            }
            tr.seen_in = self.calls;
            self.last_ids.push(v.id);
            if let Some(s) = sample {
                while tr.samples.len() >= self.max_points {
                    tr.samples.pop_front();
                }
                tr.samples.push_back(s);
                while tr.samples.front().is_some_and(|f| t - f.t > self.window) {
                    tr.samples.pop_front();
                }
            }
        }
        let calls = self.calls;
        self.unseen.clear();
        self.unseen.extend(
            self.tracks
                .iter()
                .filter(|(_, tr)| tr.seen_in != calls)
                .map(|(&id, _)| id),
        );
        self.unseen.sort_unstable();
    }
}
