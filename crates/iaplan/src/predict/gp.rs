//! Gaussian-process prediction of traffic vehicles from their observed history (SPEC §5).
//!
//! # Model
//!
//! The road runs along +x (SPEC §7), so x is the longitudinal and y the lateral axis; each is
//! an independent GP in time, conditioned on the vehicle's samples of the last
//! [`GpParams::window`] seconds: positions (noise σ_p) and the velocity components
//! `speed·(cos θ, sin θ)` (noise σ_v, σ_w), which the perception gives every sample.
//!
//! * **Longitudinal, x(t):** a constant-velocity mean with unknown (flat-prior) offset and slope
//!   plus the twice-integrated acceleration, itself a Matérn-3/2 GP:
//!   `ẍ = a`, `cov(a(t), a(t')) = σ_a² (1 + √3|t−t'|/ℓ_a) exp(−√3|t−t'|/ℓ_a)`. Matérn-3/2
//!   because driven accelerations are continuous with bounded jerk (IDM's acceleration is a
//!   smooth function of gap and speeds), which an OU acceleration (the Singer model, white
//!   jerk) is not. An acceleration seen in the history is carried on and fades over ℓ_a; the
//!   unknown future changes make σ_x grow like `t²`–`t³` over the first seconds and like
//!   `t^{3/2}` beyond ℓ_a (a car that brakes keeps the distance lost), never saturating as a
//!   stationary kernel on position would.
//! * **Lateral, y(t):** a flat-prior offset plus the integrated OU lateral velocity:
//!   `ẏ = w`, `cov(w(t), w(t')) = σ_w² exp(−|t − t'|/τ_w)`. Lateral velocity reverts to zero
//!   within τ_w, so the mean of a lane keeper stays in its lane and an ongoing lane change is
//!   carried on by about `w·τ_w`; σ_y grows like `√t` only.
//!
//! These kernels are Markov, so the GP posterior is computed exactly in state-space form
//! (Hartikainen & Särkkä 2010, "Kalman filtering and smoothing solutions to temporal
//! Gaussian process regression models"): a Kalman filter over the window's samples with the
//! exact discretisation of the kernel gives the same posterior at the last sample as the
//! batch solve `K⁻¹y` with a Cholesky factor, in O(N) instead of O(N³), using every sample
//! and both position and velocity observations (a unit test checks the two against each
//! other). The kernels' discretisation is in [`super::kernel`]. Predicting is the GP's
//! predictive distribution at `t_last + k·dt`.
//!
//! # Hyperparameters
//!
//! Fixed from the traffic model's physics (IDM following, |a| ≲ 2 m/s², lanes 4 m wide), not
//! fitted per call: a marginal-likelihood fit on a 3 s window of a car that cruises has no
//! information about how accelerations change over 10 s, and would collapse σ_a to zero for
//! cruising traffic exactly when a leader's braking is about to matter. Each default is
//! documented on its field. With the defaults, on seeded mixed traffic (see
//! `tests/predict_gp.rs`) 95 % ellipses hold the truth 95–96 % of the time at 1, 3, 5 and
//! 10 s, with mean σ_x ≈ 0.13, 1.0, 3.1, 12.6 m and σ_y ≈ 0.12, 0.38, 0.60, 0.97 m there.
//!
//! The price of calibration: under a prior in which cars do accelerate, 3 s of noisy
//! observations cannot tell a cruiser from a car accelerating at a few cm/s², so with
//! perception noise (3 cm, 5 cm/s) a cruiser's mean is off by about 0.5 m at 5 s (exact
//! observations: 0). An unannounced lane change is outside any unimodal prediction; one in
//! progress is carried on for about `w·τ_w`.
//!
//! # Cost
//!
//! [`Predictor::predict`] runs the filter over each window (≤ [`GpParams::max_points`]
//! samples, 4 + 2 states) and `n` prediction steps: about 50 µs for 20 vehicles with 3 s
//! histories at 10 Hz and `n = 20` (`tests/predict_gp.rs`, ignored timing test). A step's
//! discretisation is reused while the sampling interval stays the same; irregular sampling
//! costs a few hundred flops more per sample. Memory is bounded per id (see
//! [`super::history`]).
//!
//! # Outputs and bad input
//!
//! Heading of each predicted pose is the direction of the mean velocity (the observed heading
//! when the mean speed is below 1 m/s, and reversed when the car drives backwards), and the mean
//! x never runs backwards (traffic does not reverse). Covariances are `[σxx, 0, σyy]`, finite
//! and PSD by construction; if anything non-finite ever came out, the constant-velocity
//! prediction replaces it. A sample with a non-finite or negative number is skipped (the
//! vehicle is predicted from its older samples, propagated to the last time); a vehicle with
//! no usable sample at all is left out of [`Predictor::predict`]'s output. Histories of fewer
//! than [`GpParams::min_points`] samples are predicted by [`constant_velocity`].

use std::collections::VecDeque;

use super::history::{History, Sample};
use super::kernel::{self, congruence, Disc, Kernel};
use super::ObstaclePrediction;
use super::{constant_velocity, CvNoise};
use crate::scene::ObservedVehicle;

/// Settings of the GP predictor. [`Default`] gives the values documented on each field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpParams {
    /// Stationary σ_a of the longitudinal acceleration \[m/s²\]. Default 0.4: the RMS of the
    /// acceleration of IDM traffic that mostly cruises and now and then brakes or speeds up at
    /// up to 2 m/s² (5σ_a); 0.5 gives 97–99 % coverage of the 95 % ellipses (too timid), 0.35
    /// drops below 95 %.
    pub accel_sigma: f64,
    /// Length scale ℓ_a of the longitudinal acceleration's Matérn-3/2 kernel \[s\]. Default
    /// 3.0: an IDM manoeuvre (closing in on a leader, following its speed change) lasts a few
    /// seconds, about twice the time headway plus the leader's own manoeuvre, and the RMS jerk
    /// it implies, `√3·σ_a/ℓ_a ≈ 0.23 m/s³`, is that of comfortable driving. A shorter ℓ_a would
    /// forget an observed braking too soon and chase noise, a longer one would extrapolate it
    /// over the whole horizon.
    pub accel_length_scale: f64,
    /// Stationary σ_w of the lateral velocity \[m/s\]. Default 0.2: lane keepers weave at a
    /// few cm/s, and a lane change (4 m in 4–6 s, peak 1–1.5 m/s) is a 5–7σ_w event. Larger
    /// values buy little coverage of lane changes (a bimodal outcome no Gaussian covers) and
    /// make the planner shy of cars in adjacent lanes: at 10 s, κσ_y ≈ 1.6 m of the 2.1 m
    /// between two cars centred in neighbouring lanes.
    pub lat_speed_sigma: f64,
    /// Correlation time τ_w of the lateral velocity \[s\]. Default 1.5: lateral motion on a
    /// highway is a lane change or a correction, both over within a few seconds, so the mean
    /// stays within about `w·τ_w` of where the car is; halfway through a 4 m, 5 s lane change
    /// (2 m left at 1.26 m/s) the remainder is `w·1.6 s`.
    pub lat_speed_tau: f64,
    /// Position observation noise σ_p \[m\]. Default 0.05 (perception of a rectangle centre;
    /// also keeps the posterior well conditioned when the simulator's positions are exact).
    pub pos_noise: f64,
    /// Noise σ_v of the observed longitudinal velocity `speed·cos θ` \[m/s\]. Default 0.1.
    pub speed_noise: f64,
    /// Noise σ of the observed lateral velocity `speed·sin θ` \[m/s\]. Default 0.1 (a heading
    /// error of 3 mrad at 33 m/s).
    pub lat_speed_noise: f64,
    /// Length of the sliding window \[s\]. Default 3.0: twice τ_w and one ℓ_a,
    /// beyond which old samples barely change the posterior of the current state.
    pub window: f64,
    /// Most samples kept per vehicle. Default 40 (the 3 s window at 10 Hz, with margin). The
    /// cost of [`Predictor::predict`] is linear in it.
    pub max_points: usize,
    /// Fewest samples for the GP; shorter histories get [`constant_velocity`]. Default 5
    /// (0.4 s at 10 Hz): enough to see an acceleration at all.
    pub min_points: usize,
    /// Vehicles not seen for longer than this are forgotten \[s\]. Default 1.0: covers brief
    /// occlusions; a car gone for longer is treated as new.
    pub forget_time: f64,
    /// Noise of the constant-velocity fallback. Default [`CvNoise::default`].
    pub cv_noise: CvNoise,
    /// Hard braking seen in the last samples \[m/s²\] ([`hard_braking`]): a vehicle whose
    /// observed speed fell faster than this over the last [`GpParams::brake_window`] is
    /// predicted to keep braking at that rate to a stop, and one at a standstill to stay
    /// there. 0 turns both off. Default 4.0: above the 2 m/s² of normal driving and IDM's
    /// comfortable braking; it sees a car braking at 8 m/s² within 0.1–0.2 s (through
    /// perception noise of 0.3 m/s, within 0.5 s in 97 of 100 runs). The GP alone, whose
    /// prior makes a jump of the acceleration unlikely, takes about 0.6 s to carry such a
    /// braking on, and after a stop its smooth acceleration rebounds, so that it predicts
    /// the stopped car driving off again (or back). Over soak scenes 0..1000 the at-fault
    /// collisions went from 38 in 37 scenes to 29 in 27 (README, "Faults and the soak").
    pub brake_accel: f64,
    /// Window of the hard-braking test \[s\]. Default 0.25 (three samples at 10 Hz).
    pub brake_window: f64,
    /// A vehicle missing from the last observation is still predicted, from its history, for
    /// this long after its last sample \[s\], if it was seen at least
    /// [`GpParams::coast_min_points`] times (a confirmed track, not a one-cycle ghost).
    /// 0 turns it off. Default 1.0 (the forget time): a tracker coasts a track through a
    /// missed detection. Without it, a car that perception drops for half a second vanished
    /// from the planner's world: in the soak's scene 913 the car stopped 51 m ahead was
    /// dropped, its lane looked free, and the ego turned back into it mid-change at 20 m/s.
    pub coast_time: f64,
    /// Fewest samples of a track that is coasted ([`GpParams::coast_time`]). Default 5
    /// ([`GpParams::min_points`]).
    pub coast_min_points: usize,
}

impl Default for GpParams {
    fn default() -> Self {
        Self {
            accel_sigma: 0.4,
            accel_length_scale: 3.0,
            lat_speed_sigma: 0.2,
            lat_speed_tau: 1.5,
            pos_noise: 0.05,
            speed_noise: 0.1,
            lat_speed_noise: 0.1,
            window: 3.0,
            max_points: 40,
            min_points: 5,
            forget_time: 1.0,
            cv_noise: CvNoise::default(),
            brake_accel: 4.0,
            brake_window: 0.25,
            coast_time: 1.0,
            coast_min_points: 5,
        }
    }
}

/// A [`GpParams`] field out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum GpParamsError {
    /// The field must be finite and positive.
    #[error("GpParams::{name} = {value} must be finite and > 0")]
    NotPositive {
        /// Field name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The field must be finite and non-negative.
    #[error("GpParams::{name} = {value} must be finite and >= 0")]
    Negative {
        /// Field name.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// `max_points` must be at least 1 and at least `min_points`.
    #[error("GpParams::max_points = {max_points} must be >= max(1, min_points = {min_points})")]
    Points {
        /// `max_points`.
        max_points: usize,
        /// `min_points`.
        min_points: usize,
    },
}

impl GpParams {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), GpParamsError> {
        let positive = [
            ("accel_sigma", self.accel_sigma),
            ("accel_length_scale", self.accel_length_scale),
            ("lat_speed_sigma", self.lat_speed_sigma),
            ("lat_speed_tau", self.lat_speed_tau),
            ("pos_noise", self.pos_noise),
            ("speed_noise", self.speed_noise),
            ("lat_speed_noise", self.lat_speed_noise),
            ("window", self.window),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(GpParamsError::NotPositive { name, value });
            }
        }
        let c = self.cv_noise;
        let non_negative = [
            ("forget_time", self.forget_time),
            ("brake_accel", self.brake_accel),
            ("brake_window", self.brake_window),
            ("coast_time", self.coast_time),
            ("cv_noise.long0", c.long0),
            ("cv_noise.long_rate", c.long_rate),
            ("cv_noise.lat0", c.lat0),
            ("cv_noise.lat_rate", c.lat_rate),
        ];
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(GpParamsError::Negative { name, value });
            }
        }
        if self.max_points == 0 || self.max_points < self.min_points {
            return Err(GpParamsError::Points {
                max_points: self.max_points,
                min_points: self.min_points,
            });
        }
        Ok(())
    }
}

/// GP predictor of the traffic around the ego: keeps a bounded history per vehicle id and
/// predicts every vehicle of the last observation.
///
/// ```
/// use iaplan::predict::{GpParams, Predictor};
/// use iaplan::scene::ObservedVehicle;
///
/// let mut p = Predictor::new(GpParams::default()).unwrap();
/// for i in 0..=30 {
///     let t = 0.1 * i as f64;
///     let car = ObservedVehicle { id: 7, x: 25.0 * t, y: 2.0, heading: 0.0, speed: 25.0,
///                                 length: 4.8, width: 1.9 };
///     p.observe(t, &[car]);
/// }
/// let pred = p.predict(20, 0.5); // t = 3.0 + k·0.5 s, k = 0..=20
/// assert_eq!(pred[0].poses.len(), 21);
/// assert!((pred[0].poses[10][0] - 25.0 * 8.0).abs() < 0.1);
/// ```
#[derive(Debug, Clone)]
pub struct Predictor {
    params: GpParams,
    models: Models,
    history: History,
}

impl Predictor {
    /// Predictor with the given settings and no history; the settings are validated here
    /// ([`GpParams::validate`]).
    pub fn new(params: GpParams) -> Result<Self, GpParamsError> {
        params.validate()?;
        Ok(Self {
            history: History::new(params.window, params.max_points, params.forget_time),
            models: Models::new(&params),
            params,
        })
    }

    /// The settings.
    pub fn params(&self) -> &GpParams {
        &self.params
    }

    /// Forgets all histories.
    pub fn reset(&mut self) {
        self.history.reset();
    }

    /// Records the vehicles observed at time `t` (t increasing; a `t` not after the last
    /// call's, or not finite, resets first). Ids not seen for longer than
    /// [`GpParams::forget_time`] are dropped. A sample with a non-finite or negative number
    /// is skipped, and a repeated id keeps its first entry.
    pub fn observe(&mut self, t: f64, vehicles: &[ObservedVehicle]) {
        self.history.observe(t, vehicles);
    }

    /// Number of vehicles with a history.
    pub fn tracked(&self) -> usize {
        self.history.len()
    }

    /// Number of samples held over all vehicles.
    pub fn samples_held(&self) -> usize {
        self.history.sample_count()
    }

    /// Predictions at `t_last + k·dt`, `k = 0..=n`, for every vehicle of the last
    /// [`observe`](Self::observe) call, in that call's order (vehicles with no usable sample
    /// left out), then for the coasted tracks missing from it ([`GpParams::coast_time`]), by
    /// id; [`constant_velocity`] with [`GpParams::cv_noise`] for histories shorter
    /// than [`GpParams::min_points`].
    ///
    /// # Panics
    /// If `dt` is negative or not finite.
    pub fn predict(&self, n: usize, dt: f64) -> Vec<ObstaclePrediction> {
        assert!(
            dt.is_finite() && dt >= 0.0,
            "Predictor::predict: dt = {dt} must be finite and >= 0"
        );
        let Some(t_last) = self.history.last_t() else {
            return Vec::new();
        };
        let p = &self.params;
        let models = &self.models;
        let mut caches = Caches {
            x: DiscCache::new(&models.x),
            y: DiscCache::new(&models.y),
        };
        let step_x = models.x.disc(dt);
        let step_y = models.y.disc(dt);
        let mut out =
            Vec::with_capacity(self.history.last_ids().len() + self.history.unseen_ids().len());
        let coasted = self.history.unseen_ids().iter().filter(|&&id| {
            self.history.track(id).is_some_and(|tr| {
                tr.samples().len() >= p.coast_min_points.max(1)
                    && tr.last().is_some_and(|l| t_last - l.t <= p.coast_time)
            })
        });
        for &id in self.history.last_ids().iter().chain(coasted) {
            let Some(track) = self.history.track(id) else {
                continue;
            };
            let samples = track.samples();
            let Some(last) = track.last() else { continue };
            let pred = if samples.len() < p.min_points {
                None
            } else {
                gp_prediction(
                    id,
                    samples,
                    t_last,
                    n,
                    models,
                    &mut caches,
                    (&step_x, &step_y),
                )
            };
            let mut pred = pred.unwrap_or_else(|| cv_from(id, last, t_last, n, dt, p.cv_noise));
            if let Some((v0, a)) = hard_braking(samples, p.brake_accel, p.brake_window) {
                brake_to_stop(&mut pred, v0, a, t_last - last.t, dt);
            }
            out.push(pred);
        }
        out
    }
}

/// Fewest samples of the hard-braking and standstill tests.
const BRAKE_MIN_SAMPLES: usize = 3;
/// Significance of the hard-braking test, in standard errors of the fitted slope.
const BRAKE_SIGMAS: f64 = 3.5;
/// Largest deceleration carried on by [`brake_to_stop`] \[m/s²\] (a car's hard braking on a
/// dry road, with margin).
const BRAKE_MAX: f64 = 10.0;
/// A vehicle whose fitted speed is below this \[m/s\], and not rising faster than
/// [`STANDSTILL_ACCEL`], is at a standstill ([`hard_braking`]).
const STANDSTILL_SPEED: f64 = 0.5;
/// See [`STANDSTILL_SPEED`] \[m/s²\].
const STANDSTILL_ACCEL: f64 = 0.5;

/// Observed speed along x, `speed·cos θ` \[m/s\].
fn speed_along(s: &Sample) -> f64 {
    s.speed * s.heading.cos()
}

/// Least-squares line through the observed speed along x (`speed·cos θ`) of the last `k`
/// samples: its value at the last sample, its slope and the times' sum of squares about
/// their mean (the slope's variance is σ² over it), or `None` if the times do not spread.
fn speed_line(samples: &VecDeque<Sample>, k: usize) -> Option<(f64, f64, f64)> {
    let n = samples.len();
    let t_last = samples[n - 1].t;
    let tail = samples.range(n - k..);
    let (mut st, mut sv) = (0.0, 0.0);
    for s in tail.clone() {
        st += s.t - t_last;
        sv += speed_along(s);
    }
    let (tm, vm) = (st / k as f64, sv / k as f64);
    let (mut stt, mut stv) = (0.0, 0.0);
    for s in tail {
        let dt = s.t - t_last - tm;
        stt += dt * dt;
        stv += dt * (speed_along(s) - vm);
    }
    (stt > 0.0).then(|| {
        let slope = stv / stt;
        (vm - slope * tm, slope, stt)
    })
}

/// What the last samples (oldest first) say that the GP's smooth acceleration would miss:
/// a hard braking or a standstill. Returns `(v0, a)`: the vehicle is to be predicted braking
/// from `v0` at `a` to a stop and staying there ([`brake_to_stop`]); `None` otherwise.
///
/// * **Hard braking:** the least-squares slope of the observed speed along x over the
///   samples of the last `window` seconds (each tail of 3 up to all of them is tried; the
///   last three always, however far apart) lies
///   below `−accel` and below `−3.5` standard errors of that slope. The speed noise is
///   estimated from the whole history's second differences (`Var(v_{i+1} − 2v_i + v_{i−1})
///   = 6σ²` for white noise; a smooth speed adds nearly nothing at 10 Hz), so noisy
///   perception needs a longer tail or a harder braking to pass. `a` is the steepest slope
///   that passes (at most 10 m/s²). The GP, whose prior makes a jump of the acceleration
///   unlikely, takes about 0.6 s to carry a braking at 8 m/s² on.
/// * **Standstill:** over the same window the fitted speed is below 0.5 m/s and rises by
///   less than 0.5 m/s². The GP's smooth acceleration rebounds after a stop, so it would
///   predict a car that has just braked to a standstill driving off again at up to
///   1.5 m/s²; `(0, 1)` keeps it where it is.
///
/// `accel = 0` turns both off. Allocates nothing.
pub fn hard_braking(samples: &VecDeque<Sample>, accel: f64, window: f64) -> Option<(f64, f64)> {
    let n = samples.len();
    if accel <= 0.0 || n < BRAKE_MIN_SAMPLES {
        return None;
    }
    let t_last = samples[n - 1].t;
    let mut e2 = 0.0;
    let mut m = 0usize;
    for i in 1..n - 1 {
        let e = speed_along(&samples[i + 1]) - 2.0 * speed_along(&samples[i])
            + speed_along(&samples[i - 1]);
        e2 += e * e;
        m += 1;
    }
    let sigma = if m > 0 {
        (e2 / (6.0 * m as f64)).sqrt()
    } else {
        0.0
    };
    let mut best: Option<(f64, f64)> = None;
    let mut widest = None;
    for k in BRAKE_MIN_SAMPLES..=n {
        if k > BRAKE_MIN_SAMPLES && t_last - samples[n - k].t > window + 1e-9 {
            break;
        }
        let Some((v0, slope, stt)) = speed_line(samples, k) else {
            continue;
        };
        widest = Some((v0, slope));
        let se = sigma / stt.sqrt();
        if slope < -accel && slope < -BRAKE_SIGMAS * se {
            let a = (-slope).min(BRAKE_MAX);
            if best.is_none_or(|b| a > b.1) {
                best = Some((v0.max(0.0), a));
            }
        }
    }
    best.or_else(|| {
        widest
            .filter(|&(v0, slope)| v0 < STANDSTILL_SPEED && slope < STANDSTILL_ACCEL)
            .map(|_| (0.0, 1.0))
    })
}

/// Sets a prediction's x to where braking at `a` from `v0` (the speed `lag` seconds before its
/// first pose) to a stop takes it, from its first pose on (which stays). Lateral positions,
/// headings and covariances are kept.
fn brake_to_stop(o: &mut ObstaclePrediction, v0: f64, a: f64, lag: f64, dt: f64) {
    let dist = |t: f64| {
        let t = t.min(v0 / a);
        v0 * t - 0.5 * a * t * t
    };
    let x0 = o.poses[0][0] - dist(lag);
    let dir = o.poses[0][2].cos().signum();
    for (k, pose) in o.poses.iter_mut().enumerate().skip(1) {
        pose[0] = x0 + dir * dist(lag + k as f64 * dt);
    }
}

/// Constant-velocity prediction from `s`, moved at constant velocity to `t_last`.
fn cv_from(
    id: u64,
    s: &Sample,
    t_last: f64,
    n: usize,
    dt: f64,
    noise: CvNoise,
) -> ObstaclePrediction {
    let mut v = s.vehicle(id);
    let lag = t_last - s.t;
    if lag > 0.0 {
        v.x += v.speed * v.heading.cos() * lag;
        v.y += v.speed * v.heading.sin() * lag;
    }
    constant_velocity(&v, n, dt, noise)
}

/// The two axes' kernels and observation variances, built once from [`GpParams`].
#[derive(Debug, Clone)]
struct Models {
    x: Kernel<4>,
    y: Kernel<2>,
    /// Stationary variances of `[a, ȧ]`.
    x_prior: [f64; 2],
    /// Stationary variance of the lateral velocity.
    y_prior: f64,
    r_pos: f64,
    r_vx: f64,
    r_vy: f64,
}

impl Models {
    fn new(p: &GpParams) -> Self {
        Self {
            x: kernel::matern32_acceleration(p.accel_sigma, p.accel_length_scale),
            y: kernel::ou_velocity(p.lat_speed_sigma, p.lat_speed_tau),
            x_prior: kernel::matern32_stationary(p.accel_sigma, p.accel_length_scale),
            y_prior: p.lat_speed_sigma * p.lat_speed_sigma,
            r_pos: p.pos_noise * p.pos_noise,
            r_vx: p.speed_noise * p.speed_noise,
            r_vy: p.lat_speed_noise * p.lat_speed_noise,
        }
    }
}

/// The discretisation of the last step length (samples come at a steady rate).
#[derive(Debug, Clone, Copy)]
struct DiscCache<const N: usize> {
    h: f64,
    d: Disc<N>,
}

impl<const N: usize> DiscCache<N> {
    fn new(k: &Kernel<N>) -> Self {
        Self {
            h: 0.0,
            d: k.disc(0.0),
        }
    }

    fn get(&mut self, k: &Kernel<N>, h: f64) -> &Disc<N> {
        if (h - self.h).abs() > 1e-9 {
            self.h = h;
            self.d = k.disc(h);
        }
        &self.d
    }
}

#[derive(Debug, Clone, Copy)]
struct Caches {
    x: DiscCache<4>,
    y: DiscCache<2>,
}

/// Gaussian posterior of one axis's state (the GP's value and derivatives at one time).
#[derive(Debug, Clone, Copy)]
struct Axis<const N: usize> {
    m: [f64; N],
    p: [[f64; N]; N],
}

impl<const N: usize> Axis<N> {
    /// `m ← Φ m`, `P ← Φ P Φᵀ + Q`.
    fn step(&mut self, d: &Disc<N>) {
        let mut m = [0.0; N];
        for i in 0..N {
            for k in 0..N {
                m[i] += d.phi[i][k] * self.m[k];
            }
        }
        self.m = m;
        self.p = congruence(&d.phi, &self.p, &d.q);
    }

    /// Conditions on an observation `z` of state `i` with noise variance `r > 0`.
    fn update(&mut self, i: usize, z: f64, r: f64) {
        let s = self.p[i][i] + r;
        let col = self.p[i];
        let innov = z - self.m[i];
        for a in 0..N {
            self.m[a] += col[a] / s * innov;
            for b in a..N {
                let v = self.p[a][b] - col[a] * col[b] / s;
                self.p[a][b] = v;
                self.p[b][a] = v;
            }
        }
        // Rounding must not leave a negative variance.
        for a in 0..N {
            self.p[a][a] = self.p[a][a].max(0.0);
        }
    }
}

/// The GP posterior of both axes at the last sample, positions relative to it.
fn filter(samples: &VecDeque<Sample>, models: &Models, caches: &mut Caches) -> (Axis<4>, Axis<2>) {
    let last = samples.back().expect("non-empty history");
    let (x0, y0) = (last.x, last.y);
    let obs = |s: &Sample| {
        let (sn, cs) = s.heading.sin_cos();
        (s.x - x0, s.speed * cs, s.y - y0, s.speed * sn)
    };
    let m = models;
    let first = &samples[0];
    let (zx, zvx, zy, zvy) = obs(first);
    // Flat prior on position and longitudinal speed (the constant-velocity mean's unknown
    // coefficients): the first observation fixes them to within its noise. Stationary prior
    // on the rest.
    let mut ax = Axis {
        m: [zx, zvx, 0.0, 0.0],
        p: [
            [m.r_pos, 0.0, 0.0, 0.0],
            [0.0, m.r_vx, 0.0, 0.0],
            [0.0, 0.0, m.x_prior[0], 0.0],
            [0.0, 0.0, 0.0, m.x_prior[1]],
        ],
    };
    let mut ay = Axis {
        m: [zy, 0.0],
        p: [[m.r_pos, 0.0], [0.0, m.y_prior]],
    };
    ay.update(1, zvy, m.r_vy);
    let mut prev_t = first.t;
    for s in samples.iter().skip(1) {
        let h = s.t - prev_t;
        prev_t = s.t;
        ax.step(caches.x.get(&m.x, h));
        ay.step(caches.y.get(&m.y, h));
        let (zx, zvx, zy, zvy) = obs(s);
        ax.update(0, zx, m.r_pos);
        ax.update(1, zvx, m.r_vx);
        ay.update(0, zy, m.r_pos);
        ay.update(1, zvy, m.r_vy);
    }
    (ax, ay)
}

/// Below this mean speed \[m/s\] the heading is the observed one.
const HEADING_MIN_SPEED: f64 = 1.0;

/// The GP prediction of one vehicle, or `None` if anything came out non-finite.
fn gp_prediction(
    id: u64,
    samples: &VecDeque<Sample>,
    t_last: f64,
    n: usize,
    models: &Models,
    caches: &mut Caches,
    (step_x, step_y): (&Disc<4>, &Disc<2>),
) -> Option<ObstaclePrediction> {
    let last = samples.back()?;
    let (mut ax, mut ay) = filter(samples, models, caches);
    let lag = t_last - last.t;
    if lag > 0.0 {
        ax.step(&models.x.disc(lag));
        ay.step(&models.y.disc(lag));
    }
    // Direction of travel along x (the mean never runs back past a stop).
    let fwd = if ax.m[1] >= 0.0 { 1.0 } else { -1.0 };
    let (hs, hc) = last.heading.sin_cos();
    let mut poses = Vec::with_capacity(n + 1);
    let mut cov = Vec::with_capacity(n + 1);
    let mut x_prev = ax.m[0];
    for k in 0..=n {
        if k > 0 {
            ax.step(step_x);
            ay.step(step_y);
        }
        let mut x = ax.m[0];
        let mut vx = ax.m[1];
        if fwd * (x - x_prev) < 0.0 {
            x = x_prev;
        }
        if fwd * vx < 0.0 {
            vx = 0.0;
        }
        x_prev = x;
        let vy = ay.m[1];
        let heading = if vx.hypot(vy) >= HEADING_MIN_SPEED {
            let th = vy.atan2(vx);
            // A car driving backwards points against its velocity.
            if (th.cos() * hc + th.sin() * hs) < 0.0 {
                wrap(th + std::f64::consts::PI)
            } else {
                th
            }
        } else {
            last.heading
        };
        poses.push([last.x + x, last.y + ay.m[0], heading]);
        cov.push([ax.p[0][0].max(0.0), 0.0, ay.p[0][0].max(0.0)]);
    }
    let finite = poses.iter().flatten().chain(cov.iter().flatten());
    if !finite.clone().all(|a| a.is_finite()) {
        return None;
    }
    Some(ObstaclePrediction {
        id,
        length: last.length,
        width: last.width,
        poses,
        cov,
    })
}

/// Angle wrapped to (−π, π].
fn wrap(a: f64) -> f64 {
    use std::f64::consts::PI;
    let w = a.rem_euclid(2.0 * PI);
    if w > PI {
        w - 2.0 * PI
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cholesky_solve(a: &mut [Vec<f64>], b: &mut [f64]) {
        let n = b.len();
        for j in 0..n {
            let mut d = a[j][j];
            for k in 0..j {
                d -= a[j][k] * a[j][k];
            }
            let d = d.sqrt();
            a[j][j] = d;
            for i in j + 1..n {
                let mut s = a[i][j];
                for k in 0..j {
                    s -= a[i][k] * a[j][k];
                }
                a[i][j] = s / d;
            }
        }
        for i in 0..n {
            let mut s = b[i];
            for k in 0..i {
                s -= a[i][k] * b[k];
            }
            b[i] = s / a[i][i];
        }
        for i in (0..n).rev() {
            let mut s = b[i];
            for k in i + 1..n {
                s -= a[k][i] * b[k];
            }
            b[i] = s / a[i][i];
        }
    }

    /// The filter's posterior mean of x and ẋ at the last sample equals the batch GP solve
    /// `k*ᵀ (K + R)⁻¹ z` with the kernel written out as a matrix and a Cholesky factor (the
    /// flat priors made large but finite in the batch form).
    #[test]
    fn state_space_posterior_equals_batch_gp() {
        let models = Models::new(&GpParams::default());
        let ts: Vec<f64> = (0..12)
            .map(|i| 0.1 * i as f64 + 0.013 * (i % 3) as f64)
            .collect();
        let samples: VecDeque<Sample> = ts
            .iter()
            .map(|&t| Sample {
                t,
                x: 20.0 * t + 0.4 * t * t + 0.03 * (7.0 * t).sin(),
                y: 2.0,
                heading: 0.0,
                speed: 20.0 + 0.8 * t + 0.05 * (5.0 * t).cos(),
                length: 4.8,
                width: 1.9,
            })
            .collect();
        let mut caches = Caches {
            x: DiscCache::new(&models.x),
            y: DiscCache::new(&models.y),
        };
        let (ax, _) = filter(&samples, &models, &mut caches);
        // The kernel of the state between s ≤ t: cov(z(s), z(t)) = P(s) Φ(t − s)ᵀ, from the
        // prior at the first sample.
        let big = 1e6;
        let mut p0 = [[0.0; 4]; 4];
        p0[0][0] = big;
        p0[1][1] = big;
        p0[2][2] = models.x_prior[0];
        p0[3][3] = models.x_prior[1];
        let t0 = ts[0];
        let cov = |s: f64, t: f64| {
            let mut a = Axis { m: [0.0; 4], p: p0 };
            a.step(&models.x.disc(s - t0));
            let d = models.x.disc(t - s);
            let mut c = [[0.0; 4]; 4];
            for i in 0..4 {
                for j in 0..4 {
                    for k in 0..4 {
                        c[i][j] += a.p[i][k] * d.phi[j][k];
                    }
                }
            }
            c
        };
        let kern = |i: usize, a: usize, j: usize, b: usize| {
            if ts[i] <= ts[j] {
                cov(ts[i], ts[j])[a][b]
            } else {
                cov(ts[j], ts[i])[b][a]
            }
        };
        let x0 = samples.back().unwrap().x;
        // Observations: (sample, state, value, noise variance).
        let mut obs = Vec::new();
        for (i, s) in samples.iter().enumerate() {
            obs.push((i, 0usize, s.x - x0, models.r_pos));
            obs.push((i, 1usize, s.speed, models.r_vx));
        }
        let n = obs.len();
        let mut k = vec![vec![0.0; n]; n];
        for (r, &(i, a, _, noise)) in obs.iter().enumerate() {
            for (c, &(j, b, _, _)) in obs.iter().enumerate() {
                k[r][c] = kern(i, a, j, b) + if r == c { noise } else { 0.0 };
            }
        }
        let mut alpha: Vec<f64> = obs.iter().map(|o| o.2).collect();
        cholesky_solve(&mut k, &mut alpha);
        let last = ts.len() - 1;
        for a in 0..3 {
            let mean: f64 = obs
                .iter()
                .zip(&alpha)
                .map(|(&(j, b, _, _), al)| kern(last, a, j, b) * al)
                .sum();
            assert!(
                (mean - ax.m[a]).abs() < 1e-5 * (1.0 + mean.abs()),
                "state {a}: batch {mean} vs filter {}",
                ax.m[a]
            );
        }
    }

    #[test]
    fn wrap_is_in_range() {
        use std::f64::consts::PI;
        for a in [-7.0, -3.2, 0.0, 3.2, 7.0, PI] {
            let w = wrap(a);
            assert!(w > -PI - 1e-12 && w <= PI + 1e-12);
            assert!((w.cos() - a.cos()).abs() < 1e-12 && (w.sin() - a.sin()).abs() < 1e-12);
        }
    }

    #[test]
    fn invalid_params_are_reported() {
        assert!(GpParams::default().validate().is_ok());
        let p = GpParams {
            accel_sigma: f64::NAN,
            ..GpParams::default()
        };
        assert!(matches!(
            p.validate(),
            Err(GpParamsError::NotPositive {
                name: "accel_sigma",
                ..
            })
        ));
        let p = GpParams {
            min_points: 50,
            ..GpParams::default()
        };
        assert!(matches!(p.validate(), Err(GpParamsError::Points { .. })));
    }
}
