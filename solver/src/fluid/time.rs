//! Variable-step BDF2 in time, with a local error estimate from an extrapolated predictor.
//!
//! With `h = t_{n+1} - t_n` and `omega = h / (t_n - t_{n-1})`, the second-order backward difference is
//!
//! ```text
//! du/dt(t_{n+1}) ~ [a0 u_{n+1} + a1 u_n + a2 u_{n-1}] / h,
//! a0 = (1 + 2 omega)/(1 + omega),  a1 = -(1 + omega),  a2 = omega^2/(1 + omega),
//! ```
//!
//! L-stable (no ringing of the pressure at a sudden change, which the trapezoidal rule shows on this index-2
//! system) and zero-stable for step ratios below `1 + sqrt 2`; the controller keeps ratios below 2. The first
//! step is backward Euler.
//!
//! Error estimate (Milne's device): the predictor `u_p` extrapolates the last three solutions quadratically to
//! `t_{n+1}`. For a smooth solution both errors are multiples of `u'''`, `u - u_c = C_c u'''` and
//! `u - u_p = C_p u'''`, so the corrector's local error is `C_c / (C_p - C_c) (u_c - u_p)`; at constant steps
//! the factor is the classical `-2/11`. We compute `C_c` and `C_p` for the actual step sizes by applying both
//! formulas to `t^3 / 6`.

/// The BDF coefficients `[a0, a1, a2]` of a step of size `h` after one of size `h_prev` (`None`: the first step,
/// backward Euler).
pub fn bdf_coefficients(h: f64, h_prev: Option<f64>) -> [f64; 3] {
    match h_prev {
        None => [1.0, -1.0, 0.0],
        Some(hp) => {
            let w = h / hp;
            [(1.0 + 2.0 * w) / (1.0 + w), -(1.0 + w), w * w / (1.0 + w)]
        }
    }
}

/// The solution history of the integrator: the last three accepted states and their times (serialised in a
/// run's checkpoint).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct History {
    /// `(t_n, u_n)`, newest first, at most three.
    states: Vec<(f64, Vec<f64>)>,
    /// The size of the step that produced the newest state, as taken (not a difference of times, whose
    /// round-off would make equal steps look unequal and refactorise an unchanged matrix).
    last_step: Option<f64>,
    /// The state was steady (at rest) before the start, so the first step may use BDF2 with `u_{-1} = u_0`.
    steady_before_start: bool,
}

impl History {
    /// A history starting at `t0_s` with state `u0`, about whose past nothing is known: the first step is
    /// backward Euler.
    pub fn new(t0_s: f64, u0: Vec<f64>) -> Self {
        History { states: vec![(t0_s, u0)], last_step: None, steady_before_start: false }
    }

    /// A history starting at `t0_s` from a state that held for all earlier times. Then `u(t0 - h) = u0` exactly
    /// and the first step is already BDF2 at ratio 1. Use it only when the data also start smoothly: across a
    /// kink in time (an inflow ramp with a non-zero initial slope, as both of the paper's have) BDF2 sees
    /// `du/dt = 1.5 u_1 / h` where the truth is `u_1 / h`, and the first pressure is 50% too high. The
    /// simulation therefore starts with backward Euler ([`History::new`]).
    pub fn steady_before(t0_s: f64, u0: Vec<f64>) -> Self {
        History { states: vec![(t0_s, u0)], last_step: None, steady_before_start: true }
    }

    /// The newest time (s).
    pub fn time(&self) -> f64 {
        self.states[0].0
    }

    /// The newest state.
    pub fn current(&self) -> &[f64] {
        &self.states[0].1
    }

    /// The previous state, if any (the initial state itself, when it held before the start).
    pub fn previous(&self) -> Option<&[f64]> {
        match self.states.get(1) {
            Some(s) => Some(&s.1),
            None if self.steady_before_start => Some(&self.states[0].1),
            None => None,
        }
    }

    /// Why this history cannot be that of a problem with `n_dofs` unknowns, if it cannot (a history read back
    /// from a checkpoint): one to three states of `n_dofs` finite values, their times decreasing.
    ///
    /// # Errors
    /// The first thing wrong, in words.
    pub fn check(&self, n_dofs: usize) -> Result<(), String> {
        if self.states.is_empty() || self.states.len() > 3 {
            return Err(format!("{} solution states, not 1 to 3", self.states.len()));
        }
        for (k, (t, u)) in self.states.iter().enumerate() {
            if u.len() != n_dofs {
                return Err(format!("solution state {k} has {} values, the problem {n_dofs} unknowns", u.len()));
            }
            if !t.is_finite() || u.iter().any(|v| !v.is_finite()) {
                return Err(format!("solution state {k} is not finite"));
            }
        }
        if self.states.windows(2).any(|w| w[1].0 >= w[0].0) {
            return Err("the solution states' times do not decrease".into());
        }
        if self.last_step.is_some_and(|h| !(h.is_finite() && h > 0.0)) {
            return Err("the last step size is not a positive number".into());
        }
        Ok(())
    }

    /// The size of the last accepted step (s), if any.
    pub fn last_step(&self) -> Option<f64> {
        self.last_step
    }

    /// Accepts `u`, the result of a step of size `h`, as the newest state.
    pub fn push(&mut self, h: f64, u: Vec<f64>) {
        let t = self.time() + h;
        self.states.insert(0, (t, u));
        self.states.truncate(3);
        self.last_step = Some(h);
    }

    /// The BDF coefficients of a step of size `h` from the newest state.
    pub fn coefficients(&self, h: f64) -> [f64; 3] {
        match self.last_step() {
            None if self.steady_before_start => bdf_coefficients(h, Some(h)),
            last => bdf_coefficients(h, last),
        }
    }

    /// The predictor at `t_n + h`: polynomial extrapolation through the stored states (constant, linear or
    /// quadratic, as many as there are).
    pub fn predict(&self, h: f64) -> Vec<f64> {
        let t = self.time() + h;
        let ts: Vec<f64> = self.states.iter().map(|s| s.0).collect();
        let weights: Vec<f64> = (0..ts.len())
            .map(|i| (0..ts.len()).filter(|&j| j != i).map(|j| (t - ts[j]) / (ts[i] - ts[j])).product())
            .collect();
        let n = self.states[0].1.len();
        let mut u = vec![0.0; n];
        for (w, (_, s)) in weights.iter().zip(&self.states) {
            u.iter_mut().zip(s).for_each(|(u, s)| *u += w * s);
        }
        u
    }

    /// Linear extrapolation to `t_n + h` from the last two states (the newest alone on the first step): the
    /// second-order convecting field of the linearly implicit scheme.
    pub fn extrapolate_linear(&self, h: f64) -> Vec<f64> {
        match (self.states.get(1), self.last_step()) {
            (Some((_, prev)), Some(hp)) => {
                let w = h / hp;
                self.current().iter().zip(prev).map(|(u, p)| (1.0 + w) * u - w * p).collect()
            }
            _ => self.current().to_vec(),
        }
    }

    /// The factor `C_c / (C_p - C_c)` that turns `u_c - u_p` into the local error of a BDF2 step of size `h`,
    /// or `None` until three states are stored (the estimate needs a quadratic predictor).
    pub fn error_factor(&self, h: f64) -> Option<f64> {
        if self.states.len() < 3 {
            return None;
        }
        let (t0, t1, t2) = (self.states[0].0, self.states[1].0, self.states[2].0);
        let [a0, a1, a2] = self.coefficients(h);
        // With t_{n+1} = 0 and u = t^3/6: u(0) = u'(0) = 0, so C_c = [a1 u(t_n) + a2 u(t_{n-1})] / a0.
        let tn = t0 - (t0 + h);
        let tm = t1 - (t0 + h);
        let c_c = (a1 * tn.powi(3) / 6.0 + a2 * tm.powi(3) / 6.0) / a0;
        let tmm = t2 - (t0 + h);
        let c_p = -(tn * tm * tmm) / 6.0;
        Some(c_c / (c_p - c_c))
    }
}

/// The step-size controller: `h_new = h min(2, max(0.2, 0.9 (tol/err)^(1/3)))` within `[h_min, h_max]`.
#[derive(Clone, Copy, Debug)]
pub struct StepController {
    /// Tolerance on the relative local error of the velocity.
    pub tolerance: f64,
    /// Smallest step (s); a step that would need less fails the run.
    pub min_step_s: f64,
    /// Largest step (s).
    pub max_step_s: f64,
}

impl StepController {
    /// The next step after a step of size `h` with estimated error `err` (relative, same scale as tolerance).
    pub fn next_step(&self, h: f64, err: f64) -> f64 {
        let factor = if err <= 0.0 { 2.0 } else { (0.9 * (self.tolerance / err).powf(1.0 / 3.0)).clamp(0.2, 2.0) };
        (h * factor).clamp(self.min_step_s, self.max_step_s)
    }

    /// True when an error `err` is acceptable.
    pub fn accepts(&self, err: f64) -> bool {
        err <= self.tolerance
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_step_coefficients_and_error_factor() {
        assert_eq!(bdf_coefficients(0.1, Some(0.1)), [1.5, -2.0, 0.5]);
        let mut h = History::new(0.0, vec![0.0]);
        h.push(0.1, vec![0.0]);
        h.push(0.1, vec![0.0]);
        let f = h.error_factor(0.1).unwrap();
        assert!((f + 2.0 / 11.0).abs() < 1e-12, "{f}");
    }

    #[test]
    fn variable_bdf2_is_exact_for_quadratics() {
        // u = t^2: a0 u(t+h) + a1 u(t) + a2 u(t-hp) = h u'(t+h) exactly.
        let (t, h, hp) = (0.7, 0.13, 0.05);
        let [a0, a1, a2] = bdf_coefficients(h, Some(hp));
        let lhs = a0 * (t + h) * (t + h) + a1 * t * t + a2 * (t - hp) * (t - hp);
        assert!((lhs - h * 2.0 * (t + h)).abs() < 1e-14);
    }

    #[test]
    fn error_estimate_matches_true_error_on_a_cubic() {
        // For u' = f(t) with u = t^3, one BDF2 step from exact history: compare the estimate with the error.
        let u = |t: f64| t * t * t;
        let (t0, t1, t2, h) = (0.5, 0.42, 0.3, 0.1);
        let mut hist = History::new(t2, vec![u(t2)]);
        hist.push(t1 - t2, vec![u(t1)]);
        hist.push(t0 - t1, vec![u(t0)]);
        let [a0, a1, a2] = hist.coefficients(h);
        let t = t0 + h;
        let uc = (h * 3.0 * t * t - a1 * u(t0) - a2 * u(t1)) / a0;
        let up = hist.predict(h)[0];
        let est = hist.error_factor(h).unwrap() * (uc - up);
        assert!(((u(t) - uc) - est).abs() < 1e-12 * u(t), "true {} estimated {est}", u(t) - uc);
    }
}
