//! A small BFGS minimiser with a numerical gradient and box bounds, for the continuous time
//! alignment (two variables). Fewer evaluations than a general-purpose crate on this problem,
//! and no dependency tree.

/// Settings of [`minimize`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BfgsConfig {
    /// Most iterations.
    pub max_iterations: usize,
    /// Stop when the gradient's largest component is below this.
    pub gradient_tolerance: f64,
    /// Step of the numerical gradient, in the variables' own units (an absolute step: a
    /// relative one would span 15 frames at clip frame 60).
    pub gradient_step: f64,
    /// How the numerical gradient is differenced.
    pub differences: Differences,
    /// Armijo sufficient-decrease constant of the backtracking line search.
    pub armijo: f64,
    /// Most halvings of the line-search step.
    pub max_backtracks: usize,
    /// Stop when an iteration lowers the value by less than this fraction of it.
    pub value_tolerance: f64,
}

impl Default for BfgsConfig {
    fn default() -> Self {
        BfgsConfig {
            max_iterations: 100,
            gradient_tolerance: 1e-6,
            gradient_step: 1e-4,
            differences: Differences::Central,
            armijo: 1e-4,
            max_backtracks: 40,
            value_tolerance: 0.0,
        }
    }
}

/// How [`minimize`] differences its numerical gradient.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Differences {
    /// (f(x + h) − f(x − h)) / 2h: two evaluations per variable.
    Central,
    /// (f(x + h) − f(x)) / h, backward at an upper bound: one evaluation per variable, f(x)
    /// being known.
    Forward,
}

/// The result of [`minimize`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Minimum<const N: usize> {
    pub x: [f64; N],
    pub value: f64,
    /// Function evaluations spent.
    pub evaluations: usize,
}

/// Minimises `f` from `start` inside the box `[lower, upper]` (the iterate is clamped into it)
/// by BFGS with a central-difference gradient and a backtracking line search.
pub fn minimize<const N: usize>(
    f: impl Fn(&[f64; N]) -> f64,
    start: [f64; N],
    lower: [f64; N],
    upper: [f64; N],
    config: &BfgsConfig,
) -> Minimum<N> {
    let mut evaluations = 0;
    let mut eval = |x: &[f64; N]| {
        evaluations += 1;
        f(x)
    };
    let clamp = |x: [f64; N]| std::array::from_fn::<f64, N, _>(|i| x[i].clamp(lower[i], upper[i]));
    let mut x = clamp(start);
    let mut fx = eval(&x);
    let gradient = |x: &[f64; N], fx: f64, eval: &mut dyn FnMut(&[f64; N]) -> f64| -> [f64; N] {
        std::array::from_fn(|i| {
            let h = config.gradient_step;
            let mut a = *x;
            let mut b = *x;
            match config.differences {
                Differences::Central => {
                    a[i] = (x[i] + h).min(upper[i]);
                    b[i] = (x[i] - h).max(lower[i]);
                }
                Differences::Forward if x[i] + h <= upper[i] => a[i] = x[i] + h,
                Differences::Forward => b[i] = (x[i] - h).max(lower[i]),
            }
            if a[i] == b[i] {
                return 0.0;
            }
            let fa = if a[i] == x[i] { fx } else { eval(&a) };
            let fb = if b[i] == x[i] { fx } else { eval(&b) };
            (fa - fb) / (a[i] - b[i])
        })
    };
    let mut g = gradient(&x, fx, &mut eval);
    // Inverse Hessian approximation, starting at the identity.
    let mut h = [[0.0; N]; N];
    for (i, row) in h.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _ in 0..config.max_iterations {
        if g.iter().all(|v| v.abs() < config.gradient_tolerance) {
            break;
        }
        let mut p: [f64; N] = std::array::from_fn(|i| -(0..N).map(|j| h[i][j] * g[j]).sum::<f64>());
        let mut slope: f64 = (0..N).map(|i| p[i] * g[i]).sum();
        if slope >= 0.0 {
            // Not a descent direction: reset to steepest descent.
            h = [[0.0; N]; N];
            for (i, row) in h.iter_mut().enumerate() {
                row[i] = 1.0;
            }
            p = std::array::from_fn(|i| -g[i]);
            slope = -(0..N).map(|i| g[i] * g[i]).sum::<f64>();
        }
        let mut step = 1.0;
        let mut accepted = None;
        for _ in 0..config.max_backtracks {
            let candidate = clamp(std::array::from_fn(|i| x[i] + step * p[i]));
            let fc = eval(&candidate);
            if fc <= fx + config.armijo * step * slope {
                accepted = Some((candidate, fc));
                break;
            }
            step *= 0.5;
        }
        let Some((x_new, f_new)) = accepted else {
            break;
        };
        let g_new = gradient(&x_new, f_new, &mut eval);
        let s: [f64; N] = std::array::from_fn(|i| x_new[i] - x[i]);
        let y: [f64; N] = std::array::from_fn(|i| g_new[i] - g[i]);
        let sy: f64 = (0..N).map(|i| s[i] * y[i]).sum();
        if sy > 1e-12 {
            // H ← (I − ρ s yᵀ) H (I − ρ y sᵀ) + ρ s sᵀ
            let rho = 1.0 / sy;
            let hy: [f64; N] = std::array::from_fn(|i| (0..N).map(|j| h[i][j] * y[j]).sum());
            let yhy: f64 = (0..N).map(|i| y[i] * hy[i]).sum();
            let mut next = h;
            for i in 0..N {
                for j in 0..N {
                    next[i][j] += -rho * (hy[i] * s[j] + s[i] * hy[j])
                        + (rho * rho * yhy + rho) * s[i] * s[j];
                }
            }
            h = next;
        }
        let moved = s.iter().map(|v| v.abs()).fold(0.0, f64::max);
        let gain = fx - f_new;
        x = x_new;
        fx = f_new;
        g = g_new;
        if moved < 1e-12 || gain <= config.value_tolerance * fx.abs() {
            break;
        }
    }
    Minimum {
        x,
        value: fx,
        evaluations,
    }
}
