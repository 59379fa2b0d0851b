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
//!   plus the twice-integrated Ornstein–Uhlenbeck acceleration (the Singer model):
//!   `ẍ = a`, `cov(a(t), a(t')) = σ_a² exp(−|t − t'|/τ_a)`. An acceleration observed in the
//!   history is extrapolated and decays with τ_a; its future changes make σ_x grow like
//!   `σ_a t²/2` for `t ≪ τ_a` and like `t^{3/2}` beyond (a car that brakes keeps the lost
//!   distance), never saturating as a stationary kernel on position would.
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
//! other). Predicting is the GP's predictive distribution at `t_last + k·dt`.
//!
//! # Hyperparameters
//!
//! Fixed from the traffic model's physics (IDM following, |a| ≲ 2 m/s², lanes 4 m wide), not
//! fitted per call: a marginal-likelihood fit on a 3 s window of a car that cruises has no
//! information about how accelerations change over 10 s, and would collapse σ_a to zero for
//! cruising traffic exactly when a leader's braking is about to matter. Each default is
//! documented on its field. With the defaults, on seeded mixed traffic (see
//! `tests/predict_gp.rs`) 95 % ellipses hold the truth 96–97 % of the time at 1, 3 and 5 s.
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

use super::history::{History, Sample};
use super::{constant_velocity, CvNoise};
use crate::formulation::ObstaclePrediction;
use crate::scene::ObservedVehicle;

/// Settings of the GP predictor. [`Default`] gives the values documented on each field.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpParams {
    /// Stationary σ_a of the longitudinal acceleration \[m/s²\]. Default 0.5: the RMS of the
    /// acceleration of IDM traffic that mostly cruises and now and then brakes or speeds up at
    /// up to 2 m/s² (4σ_a).
    pub accel_sigma: f64,
    /// Correlation time τ_a of the longitudinal acceleration \[s\]. Default 2.5: an IDM
    /// manoeuvre (closing in on a leader, following its speed change) lasts a few seconds,
    /// about the time headway plus the leader's own manoeuvre; a shorter τ_a would forget an
    /// observed braking too soon, a longer one would extrapolate it for the whole horizon.
    pub accel_tau: f64,
    /// Stationary σ_w of the lateral velocity \[m/s\]. Default 0.25: lane keepers weave at a
    /// few cm/s, and a lane change (4 m in 4–6 s, peak ≈ 1 m/s) is a 4σ_w event.
    pub lat_speed_sigma: f64,
    /// Correlation time τ_w of the lateral velocity \[s\]. Default 1.0: lateral motion on a
    /// highway is a lane change or a correction, both over within a few seconds, so the mean
    /// stays within about `w·τ_w` of where the car is.
    pub lat_speed_tau: f64,
    /// Position observation noise σ_p \[m\]. Default 0.05 (perception of a rectangle centre;
    /// also keeps the posterior well conditioned when the simulator's positions are exact).
    pub pos_noise: f64,
    /// Noise σ_v of the observed longitudinal velocity `speed·cos θ` \[m/s\]. Default 0.1.
    pub speed_noise: f64,
    /// Noise σ of the observed lateral velocity `speed·sin θ` \[m/s\]. Default 0.1 (a heading
    /// error of 3 mrad at 33 m/s).
    pub lat_speed_noise: f64,
    /// Length of the sliding window \[s\]. Default 3.0: longer than τ_w and comparable to τ_a,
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
}

impl Default for GpParams {
    fn default() -> Self {
        Self {
            accel_sigma: 0.5,
            accel_tau: 2.5,
            lat_speed_sigma: 0.25,
            lat_speed_tau: 1.0,
            pos_noise: 0.05,
            speed_noise: 0.1,
            lat_speed_noise: 0.1,
            window: 3.0,
            max_points: 40,
            min_points: 5,
            forget_time: 1.0,
            cv_noise: CvNoise::default(),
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
            ("accel_tau", self.accel_tau),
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
/// let mut p = Predictor::new(GpParams::default());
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
    history: History,
}

impl Predictor {
    /// Predictor with the given settings and no history.
    ///
    /// # Panics
    /// If `params` fails [`GpParams::validate`].
    pub fn new(params: GpParams) -> Self {
        if let Err(e) = params.validate() {
            panic!("{e}");
        }
        Self {
            history: History::new(params.window, params.max_points, params.forget_time),
            params,
        }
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
    /// left out); [`constant_velocity`] with [`GpParams::cv_noise`] for histories shorter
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
        let models = Models::new(p);
        let mut caches = Caches {
            x: DiscCache::new(models.x),
            y: DiscCache::new(models.y),
        };
        let step_x = Disc::<3>::new(dt, models.x);
        let step_y = Disc::<2>::new(dt, models.y);
        let mut out = Vec::with_capacity(self.history.last_ids().len());
        for &id in self.history.last_ids() {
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
                    &models,
                    &mut caches,
                    (&step_x, &step_y),
                )
            };
            out.push(pred.unwrap_or_else(|| cv_from(id, last, t_last, n, dt, p.cv_noise)));
        }
        out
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

/// One axis's kernel: `τ` of its OU component, the white-noise spectral density `q = 2σ²/τ`
/// driving it, its stationary variance `σ²`, and the observation variances.
#[derive(Debug, Clone, Copy)]
struct AxisModel {
    tau: f64,
    q: f64,
    stationary: f64,
    r_pos: f64,
    r_vel: f64,
}

#[derive(Debug, Clone, Copy)]
struct Models {
    x: AxisModel,
    y: AxisModel,
}

impl Models {
    fn new(p: &GpParams) -> Self {
        let axis = |sigma: f64, tau: f64, r_vel: f64| AxisModel {
            tau,
            q: 2.0 * sigma * sigma / tau,
            stationary: sigma * sigma,
            r_pos: p.pos_noise * p.pos_noise,
            r_vel: r_vel * r_vel,
        };
        Self {
            x: axis(p.accel_sigma, p.accel_tau, p.speed_noise),
            y: axis(p.lat_speed_sigma, p.lat_speed_tau, p.lat_speed_noise),
        }
    }
}

/// Horner evaluation of `Σ c_i x^i`.
fn poly(c: &[f64; 8], x: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, &ci| acc * x + ci)
}

/// Exact discretisation over `h` of the Singer model `[p, v, a]`, `ṗ = v`, `v̇ = a`,
/// `ȧ = −a/τ + ξ` with unit white-noise density: `(Φ(h), Q(h))`,
/// `Q = ∫₀ʰ g(s) g(s)ᵀ ds`, `g = Φ(s)·e₃`. With `x = h/τ`, each entry is `h^p·f(x)`; the
/// closed forms lose digits to cancellation for small `x`, where their Taylor series
/// (exact to ~1e-12 for `x < 0.25`) is used instead.
fn singer(h: f64, tau: f64) -> ([[f64; 3]; 3], [[f64; 3]; 3]) {
    let x = h / tau;
    let e1 = (-x).exp();
    let em1 = -(-x).exp_m1(); // 1 − e^{−x}
    let em2 = -(-2.0 * x).exp_m1(); // 1 − e^{−2x}
    let p12 = if x > 0.0 { em1 / x } else { 1.0 };
    let s22 = if x > 0.0 { em2 / (2.0 * x) } else { 1.0 };
    let (p02, s00, s01, s02, s11, s12);
    if x < 0.25 {
        const P02: [f64; 8] = [
            1.0 / 2.0,
            -1.0 / 6.0,
            1.0 / 24.0,
            -1.0 / 120.0,
            1.0 / 720.0,
            -1.0 / 5040.0,
            1.0 / 40320.0,
            -1.0 / 362880.0,
        ];
        const S00: [f64; 8] = [
            1.0 / 20.0,
            -1.0 / 36.0,
            5.0 / 504.0,
            -1.0 / 360.0,
            17.0 / 25920.0,
            -41.0 / 302400.0,
            167.0 / 6652800.0,
            -23.0 / 5443200.0,
        ];
        const S01: [f64; 8] = [
            1.0 / 8.0,
            -1.0 / 12.0,
            5.0 / 144.0,
            -1.0 / 90.0,
            17.0 / 5760.0,
            -41.0 / 60480.0,
            167.0 / 1209600.0,
            -23.0 / 907200.0,
        ];
        const S02: [f64; 8] = [
            1.0 / 6.0,
            -1.0 / 6.0,
            11.0 / 120.0,
            -13.0 / 360.0,
            19.0 / 1680.0,
            -1.0 / 336.0,
            247.0 / 362880.0,
            -251.0 / 1814400.0,
        ];
        const S11: [f64; 8] = [
            1.0 / 3.0,
            -1.0 / 4.0,
            7.0 / 60.0,
            -1.0 / 24.0,
            31.0 / 2520.0,
            -1.0 / 320.0,
            127.0 / 181440.0,
            -17.0 / 120960.0,
        ];
        const S12: [f64; 8] = [
            1.0 / 2.0,
            -1.0 / 2.0,
            7.0 / 24.0,
            -1.0 / 8.0,
            31.0 / 720.0,
            -1.0 / 80.0,
            127.0 / 40320.0,
            -17.0 / 24192.0,
        ];
        p02 = poly(&P02, x);
        s00 = poly(&S00, x);
        s01 = poly(&S01, x);
        s02 = poly(&S02, x);
        s11 = poly(&S11, x);
        s12 = poly(&S12, x);
    } else {
        let e2 = e1 * e1;
        let (x2, x3) = (x * x, x * x * x);
        p02 = (x - em1) / x2;
        s00 = (x3 / 3.0 - x2 + x - 2.0 * x * e1 + 0.5 * em2) / (x3 * x2);
        s01 = (0.5 * x2 - x + x * e1 + 0.5 - e1 + 0.5 * e2) / (x2 * x2);
        s02 = (em2 - 2.0 * x * e1) / (2.0 * x3);
        s11 = (x - 1.5 + 2.0 * e1 - 0.5 * e2) / x3;
        s12 = em1 * em1 / (2.0 * x2);
    }
    let (h2, h3) = (h * h, h * h * h);
    let phi = [[1.0, h, h2 * p02], [0.0, 1.0, h * p12], [0.0, 0.0, e1]];
    let q00 = h3 * h2 * s00;
    let q01 = h2 * h2 * s01;
    let q02 = h3 * s02;
    let q11 = h3 * s11;
    let q12 = h2 * s12;
    let q22 = h * s22;
    let q = [[q00, q01, q02], [q01, q11, q12], [q02, q12, q22]];
    (phi, q)
}

/// Transition and process noise over one step of an axis with `N` states: the Singer model
/// for `N = 3` (`[x, vx, ax]`), its lower-right block for `N = 2` (`[y, w]`, OU velocity).
#[derive(Debug, Clone, Copy)]
struct Disc<const N: usize> {
    phi: [[f64; N]; N],
    q: [[f64; N]; N],
}

impl<const N: usize> Disc<N> {
    fn new(h: f64, m: AxisModel) -> Self {
        let (phi3, q3) = singer(h, m.tau);
        let o = 3 - N;
        let mut d = Self {
            phi: [[0.0; N]; N],
            q: [[0.0; N]; N],
        };
        for i in 0..N {
            for j in 0..N {
                d.phi[i][j] = phi3[i + o][j + o];
                d.q[i][j] = m.q * q3[i + o][j + o];
            }
        }
        d
    }
}

/// The discretisation of the last step length (samples come at a steady rate).
#[derive(Debug, Clone, Copy)]
struct DiscCache<const N: usize> {
    model: AxisModel,
    h: f64,
    d: Disc<N>,
}

impl<const N: usize> DiscCache<N> {
    fn new(model: AxisModel) -> Self {
        Self {
            model,
            h: 0.0,
            d: Disc::new(0.0, model),
        }
    }

    fn get(&mut self, h: f64) -> &Disc<N> {
        if (h - self.h).abs() > 1e-9 {
            self.h = h;
            self.d = Disc::new(h, self.model);
        }
        &self.d
    }
}

#[derive(Debug, Clone, Copy)]
struct Caches {
    x: DiscCache<3>,
    y: DiscCache<2>,
}

/// Gaussian posterior of one axis's state (the GP's value and derivatives at one time).
#[derive(Debug, Clone, Copy)]
struct Axis<const N: usize> {
    m: [f64; N],
    p: [[f64; N]; N],
}

impl<const N: usize> Axis<N> {
    /// `m ← Φ m`, `P ← Φ P Φᵀ + Q` (kept exactly symmetric).
    fn step(&mut self, d: &Disc<N>) {
        let mut m = [0.0; N];
        let mut fp = [[0.0; N]; N];
        for i in 0..N {
            for k in 0..N {
                m[i] += d.phi[i][k] * self.m[k];
                for j in 0..N {
                    fp[i][j] += d.phi[i][k] * self.p[k][j];
                }
            }
        }
        for i in 0..N {
            for j in i..N {
                let mut s = d.q[i][j];
                for k in 0..N {
                    s += fp[i][k] * d.phi[j][k];
                }
                self.p[i][j] = s;
                self.p[j][i] = s;
            }
        }
        self.m = m;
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
fn filter(
    samples: &std::collections::VecDeque<Sample>,
    models: &Models,
    caches: &mut Caches,
) -> (Axis<3>, Axis<2>) {
    let last = samples.back().expect("non-empty history");
    let (x0, y0) = (last.x, last.y);
    let obs = |s: &Sample| {
        let (sn, cs) = s.heading.sin_cos();
        (s.x - x0, s.speed * cs, s.y - y0, s.speed * sn)
    };
    let (mx, my) = (models.x, models.y);
    let first = &samples[0];
    let (zx, zvx, zy, zvy) = obs(first);
    // Flat prior on position and longitudinal speed (the CV mean's unknown coefficients):
    // the first observation fixes them to within its noise. Stationary prior on the OU states.
    let mut ax = Axis {
        m: [zx, zvx, 0.0],
        p: [
            [mx.r_pos, 0.0, 0.0],
            [0.0, mx.r_vel, 0.0],
            [0.0, 0.0, mx.stationary],
        ],
    };
    let mut ay = Axis {
        m: [zy, 0.0],
        p: [[my.r_pos, 0.0], [0.0, my.stationary]],
    };
    ay.update(1, zvy, my.r_vel);
    let mut prev_t = first.t;
    for s in samples.iter().skip(1) {
        let h = s.t - prev_t;
        prev_t = s.t;
        ax.step(caches.x.get(h));
        ay.step(caches.y.get(h));
        let (zx, zvx, zy, zvy) = obs(s);
        ax.update(0, zx, mx.r_pos);
        ax.update(1, zvx, mx.r_vel);
        ay.update(0, zy, my.r_pos);
        ay.update(1, zvy, my.r_vel);
    }
    (ax, ay)
}

/// Below this mean speed \[m/s\] the heading is the observed one.
const HEADING_MIN_SPEED: f64 = 1.0;

/// The GP prediction of one vehicle, or `None` if anything came out non-finite.
fn gp_prediction(
    id: u64,
    samples: &std::collections::VecDeque<Sample>,
    t_last: f64,
    n: usize,
    models: &Models,
    caches: &mut Caches,
    (step_x, step_y): (&Disc<3>, &Disc<2>),
) -> Option<ObstaclePrediction> {
    let last = samples.back()?;
    let (mut ax, mut ay) = filter(samples, models, caches);
    let lag = t_last - last.t;
    if lag > 0.0 {
        ax.step(&Disc::new(lag, models.x));
        ay.step(&Disc::new(lag, models.y));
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

    /// `Φ` and `Q` agree with the midpoint-rule integral of their definitions, on both sides
    /// of the series/closed-form switch.
    #[test]
    fn singer_discretisation_matches_quadrature() {
        for &(h, tau) in &[(0.1, 2.5), (0.5, 2.5), (0.6, 2.5), (3.0, 1.0), (0.1, 1e9)] {
            let (phi, q) = singer(h, tau);
            let b = 1.0 / tau;
            let g = |s: f64| {
                let e = (-b * s).exp();
                [(b * s - 1.0 + e) / (b * b), (1.0 - e) / b, e]
            };
            let m = 20_000;
            let mut qn = [[0.0; 3]; 3];
            for i in 0..m {
                let s = (i as f64 + 0.5) * h / m as f64;
                let gs = if tau > 1e6 {
                    [s * s / 2.0, s, 1.0]
                } else {
                    g(s)
                };
                for a in 0..3 {
                    for c in 0..3 {
                        qn[a][c] += gs[a] * gs[c] * h / m as f64;
                    }
                }
            }
            for a in 0..3 {
                for c in 0..3 {
                    let tol = 1e-6 * qn[a][c].abs().max(1e-300);
                    assert!(
                        (q[a][c] - qn[a][c]).abs() <= tol,
                        "h={h} tau={tau} Q[{a}][{c}] {} vs {}",
                        q[a][c],
                        qn[a][c]
                    );
                }
            }
            let gh = if tau > 1e6 {
                [h * h / 2.0, h, 1.0]
            } else {
                g(h)
            };
            for a in 0..3 {
                assert!(
                    (phi[a][2] - gh[a]).abs() <= 1e-9 * gh[a].abs().max(1.0),
                    "h={h} tau={tau} phi[{a}][2] {} vs {}",
                    phi[a][2],
                    gh[a]
                );
            }
        }
    }

    /// Kernel of the state `[p, v, a]` between times `s ≤ t` under the prior the filter
    /// starts from at `t0`: `cov(z(s), z(t)) = P(s) Φ(t − s)ᵀ`.
    fn prior_cov(t0: f64, s: f64, t: f64, p0: &[[f64; 3]; 3], m: AxisModel) -> [[f64; 3]; 3] {
        let mut a = Axis {
            m: [0.0; 3],
            p: *p0,
        };
        if s > t0 {
            a.step(&Disc::new(s - t0, m));
        }
        let d = Disc::<3>::new(t - s, m);
        let mut c = [[0.0; 3]; 3];
        for i in 0..3 {
            for j in 0..3 {
                for k in 0..3 {
                    c[i][j] += a.p[i][k] * d.phi[j][k];
                }
            }
        }
        c
    }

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

    /// The filter's posterior of x and ẋ at the last sample equals the batch GP solve with
    /// the kernel written out as a matrix and a Cholesky factor (flat priors made large but
    /// finite in the batch form).
    #[test]
    fn state_space_posterior_equals_batch_gp() {
        let p = GpParams::default();
        let models = Models::new(&p);
        let m = models.x;
        let ts: Vec<f64> = (0..12)
            .map(|i| 0.1 * i as f64 + 0.013 * (i % 3) as f64)
            .collect();
        let samples: std::collections::VecDeque<Sample> = ts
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
            x: DiscCache::new(models.x),
            y: DiscCache::new(models.y),
        };
        let (ax, _) = filter(&samples, &models, &mut caches);
        // Batch: prior at t0 with huge variance on p and v (the flat prior), stationary a.
        let big = 1e6;
        let p0 = [[big, 0.0, 0.0], [0.0, big, 0.0], [0.0, 0.0, m.stationary]];
        let t0 = ts[0];
        let x0 = samples.back().unwrap().x;
        // Observations: (time index, state index, value, noise variance).
        let mut obs = Vec::new();
        for (i, s) in samples.iter().enumerate() {
            obs.push((i, 0usize, s.x - x0, m.r_pos));
            obs.push((i, 1usize, s.speed, m.r_vel));
        }
        let kern = |i: usize, a: usize, j: usize, b: usize| {
            if ts[i] <= ts[j] {
                prior_cov(t0, ts[i], ts[j], &p0, m)[a][b]
            } else {
                prior_cov(t0, ts[j], ts[i], &p0, m)[b][a]
            }
        };
        let nobs = obs.len();
        let mut k = vec![vec![0.0; nobs]; nobs];
        for (r, &(i, a, _, noise)) in obs.iter().enumerate() {
            for (c, &(j, b, _, _)) in obs.iter().enumerate() {
                k[r][c] = kern(i, a, j, b) + if r == c { noise } else { 0.0 };
            }
        }
        let mut alpha: Vec<f64> = obs.iter().map(|o| o.2).collect();
        cholesky_solve(&mut k, &mut alpha);
        let last = ts.len() - 1;
        for a in 0..2 {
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
        for a in [-7.0, -3.2, 0.0, 3.2, 7.0, std::f64::consts::PI] {
            let w = wrap(a);
            assert!(w > -std::f64::consts::PI - 1e-12 && w <= std::f64::consts::PI + 1e-12);
            assert!((w.cos() - a.cos()).abs() < 1e-12 && (w.sin() - a.sin()).abs() < 1e-12);
        }
    }
}
