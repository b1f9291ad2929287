//! Simulation parameters: those of Table 8.1, named as the presets and the Python side name
//! them, plus the few the thesis uses without listing them there (the residual boost of
//! §5.1, the far-end edge snap of §5.2, the finishing angle of §6.4, the widening, glaze and
//! curl settings of Chapter 6; docs/thesis-notes.md, "Parameters beyond Table 8.1").

use std::fmt;

/// One parameter's documentation, as `crackle presets --keys` shows it.
pub struct ParamSpec {
    pub name: &'static str,
    pub symbol: &'static str,
    pub default: f64,
    pub integer: bool,
    pub equation: &'static str,
    pub doc: &'static str,
}

macro_rules! params {
    ($( $field:ident : $ty:ident = $default:expr, $symbol:expr, $eq:expr, $doc:expr; )*) => {
        /// Every parameter of a run. Defaults are Table 8.1's except χ (0, as §4.2.6 says).
        #[derive(Clone, Debug, PartialEq)]
        pub struct Params { $( #[doc = $doc] pub $field: $ty, )* }

        impl Default for Params {
            fn default() -> Self { Params { $( $field: $default, )* } }
        }

        /// The table of all parameters, in a stable order.
        pub const SPECS: &[ParamSpec] = &[ $( ParamSpec {
            name: stringify!($field), symbol: $symbol, default: $default as f64,
            integer: params!(@int $ty), equation: $eq, doc: $doc,
        }, )* ];

        impl Params {
            /// Sets one parameter by name; integers must be integral and non-negative.
            pub fn set(&mut self, name: &str, value: f64) -> Result<(), ParamError> {
                match name {
                    $( stringify!($field) => { self.$field = params!(@conv $ty, name, value); } )*
                    _ => return Err(ParamError::Unknown {
                        name: name.to_string(), nearest: nearest(name) }),
                }
                Ok(())
            }
            /// All parameters as (name, value) pairs, in `SPECS` order.
            pub fn to_pairs(&self) -> Vec<(&'static str, f64)> {
                vec![ $( (stringify!($field), self.$field as f64), )* ]
            }
        }
    };
    (@int f64) => { false };
    (@int u32) => { true };
    (@conv f64, $name:expr, $v:expr) => {{
        if !$v.is_finite() { return Err(ParamError::Invalid { name: $name.to_string(),
            why: format!("must be a finite number, got {}", $v) }); }
        $v
    }};
    (@conv u32, $name:expr, $v:expr) => {{
        if !($v >= 0.0) || $v.fract() != 0.0 || $v > u32::MAX as f64 {
            return Err(ParamError::Invalid { name: $name.to_string(),
                why: format!("must be a non-negative whole number, got {}", $v) });
        }
        $v as u32
    }};
}

params! {
    toughness: f64 = 0.5, "τ", "5.2", "material toughness threshold: a node fails when v⁺ > τ";
    iterations: u32 = 200, "N_T", "", "total number of iterations";
    cracks_per_iteration: u32 = 3, "η", "", "cracks created per iteration";
    cracks_fraction: f64 = 0.0, "", "", "fractional part of η: one crack more on this share of the iterations, spread evenly (set by the spacing sizing, which scales η by the cells a surface holds; 0: η exactly)";
    relax_steps: u32 = 5, "R", "4.1", "relaxation steps per iteration";
    relax_rate: f64 = 0.01, "Δt", "4.1", "relaxation rate (time step of the explicit relaxation)";
    initial_shrinkage: f64 = 0.1, "initial c", "4.8", "uniform shrinkage added once at the start";
    shrinkage_rate: f64 = 0.0, "c", "4.8", "uniform shrinkage added every iteration";
    propagation: f64 = 0.5, "α", "5.3", "crack propagation factor: share of the residual handed to new tips";
    shrinkage_noise: f64 = 0.0, "χ", "4.13", "shrinkage noise: r₁ ~ U[0, χ] added to c per triangle";
    stress_noise: f64 = 0.0, "ψ", "4.14", "stress noise: r₂ ~ U[0, ψ] added to σ_xy per triangle";
    residual_boost: f64 = 0.0, "", "5.2", "constant added to the residual v* (§5.1; 0.25 for glaze)";
    snap_angle: f64 = 15.0, "θ₁", "Fig. 5.2", "degrees: a crack branch this close to an edge follows it";
    backcrack_angle: f64 = 25.0, "θ₂", "Fig. 5.2", "degrees: a branch this close to a crack edge is dropped";
    edge_snap: f64 = 0.2, "", "§5.2", "fraction of an edge's length within which a split snaps to its end";
    relief_radius: f64 = 2.5, "", "§5.1", "mean edges: a node this close to a crack made earlier in the same iteration waits for the next relaxation";
    slide_outline: u32 = 0, "", "§4.1", "1: outline nodes move along the outline only (a patch cut from a larger flat: no fringe); 0: free, or held where fixed";
    beta_clamp: f64 = 8.0, "m", "5.4", "multiplier of the mean largest singular value of β (clamp ζ)";
    finish_angle: f64 = 75.0, "θ_f", "§6.4", "degrees: crack edges meeting below this angle make a tip to finish";
    displacement_gain: f64 = 1.0, "γ", "6.2", "gain of the accumulated relaxation displacement (widening)";
    crack_width: f64 = 1.0, "", "6.2", "scale of the widening displacement";
    crack_depth: f64 = 0.5, "", "Fig. 6.5", "depth of the crack side walls, in mean edge lengths";
    glaze_width: f64 = 2.0, "m", "6.1", "glaze shading distance scale, in mean edge lengths";
    curl_xi: f64 = 0.3, "ξ", "6.3", "curl: share of the in-surface displacement direction";
    curl_mu: f64 = 5.0, "μ", "6.3", "curl: scale of the curl displacement";
    curl_iterations: u32 = 10, "m", "6.4", "curl: propagation iterations";
    curl_gamma: f64 = 0.2, "γ", "6.4", "curl: normal weight at the first propagation iteration";
}

#[derive(Clone, Debug, PartialEq)]
pub enum ParamError {
    Unknown {
        name: String,
        nearest: Option<&'static str>,
    },
    Invalid {
        name: String,
        why: String,
    },
}

impl fmt::Display for ParamError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ParamError::Unknown {
                name,
                nearest: Some(n),
            } => {
                write!(f, "unknown parameter '{name}'; did you mean '{n}'? (`crackle presets --keys` lists them)")
            }
            ParamError::Unknown {
                name,
                nearest: None,
            } => {
                write!(
                    f,
                    "unknown parameter '{name}' (`crackle presets --keys` lists them)"
                )
            }
            ParamError::Invalid { name, why } => write!(f, "parameter '{name}' {why}"),
        }
    }
}

impl std::error::Error for ParamError {}

/// The valid name closest to `name` by edit distance.
pub fn nearest(name: &str) -> Option<&'static str> {
    SPECS
        .iter()
        .map(|s| (edit_distance(name, s.name), s.name))
        .min()
        .filter(|(d, _)| *d <= name.len().max(3))
        .map(|(_, n)| n)
}

fn edit_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for i in 1..=a.len() {
        let mut prev = row[0];
        row[0] = i;
        for j in 1..=b.len() {
            let cur = row[j];
            row[j] = (row[j] + 1)
                .min(row[j - 1] + 1)
                .min(prev + usize::from(a[i - 1] != b[j - 1]));
            prev = cur;
        }
    }
    row[b.len()]
}

/// Upper bound of `iterations` (and `curl_iterations`).
pub const MAX_ITERATIONS: u32 = 1_000_000;
/// Upper bound of `relax_steps` (per iteration).
pub const MAX_RELAX_STEPS: u32 = 100_000;
/// Upper bound of `cracks_per_iteration`.
pub const MAX_CRACKS_PER_ITERATION: u32 = 1_000_000;
/// Upper bound of a stress amount (shrinkage and noise): far above physical settings, far
/// below overflow in relaxation.
pub const MAX_AMOUNT: f64 = 1e6;

impl Params {
    /// Range checks across parameters: α outside [0, 1] (ρ then grows without bound, §5.1),
    /// Δt ≤ 0, negative amounts that must be non-negative.
    pub fn validate(&self) -> Result<(), ParamError> {
        let bad = |name: &str, why: &str| {
            Err(ParamError::Invalid {
                name: name.into(),
                why: why.into(),
            })
        };
        if !(0.0..=1.0).contains(&self.propagation) {
            return bad(
                "propagation",
                "(α) must lie in [0, 1]: above 1 the residual grows without bound (§5.1)",
            );
        }
        if !(self.relax_rate > 0.0) {
            return bad("relax_rate", "(Δt) must be > 0");
        }
        if !(self.toughness >= 0.0) {
            return bad("toughness", "(τ) must be ≥ 0");
        }
        for (n, v) in [
            ("shrinkage_noise", self.shrinkage_noise),
            ("stress_noise", self.stress_noise),
            ("displacement_gain", self.displacement_gain),
            ("crack_width", self.crack_width),
            ("crack_depth", self.crack_depth),
            ("glaze_width", self.glaze_width),
        ] {
            if v < 0.0 {
                return bad(n, "must be ≥ 0");
            }
        }
        if !(0.0..90.0).contains(&self.snap_angle) || !(0.0..90.0).contains(&self.backcrack_angle) {
            return bad(
                "snap_angle",
                "and backcrack_angle must be in [0, 90) degrees",
            );
        }
        if self.slide_outline > 1 {
            return bad("slide_outline", "must be 0 (free or held) or 1 (sliding)");
        }
        if !(self.relief_radius >= 0.0 && self.relief_radius <= 1e3) {
            return bad("relief_radius", "must be in [0, 1000] mean edges");
        }
        if !(0.0..1.0).contains(&self.cracks_fraction) {
            return bad("cracks_fraction", "must be in [0, 1)");
        }
        if !(0.0..0.5).contains(&self.edge_snap) {
            return bad("edge_snap", "must be in [0, 0.5)");
        }
        if !(self.beta_clamp > 0.0) {
            return bad("beta_clamp", "(m) must be > 0");
        }
        // counts that make a run take days (or overflow a counter) are refused up front
        for (n, v, max) in [
            ("iterations", self.iterations, MAX_ITERATIONS),
            ("relax_steps", self.relax_steps, MAX_RELAX_STEPS),
            (
                "cracks_per_iteration",
                self.cracks_per_iteration,
                MAX_CRACKS_PER_ITERATION,
            ),
            ("curl_iterations", self.curl_iterations, MAX_ITERATIONS),
        ] {
            if v > max {
                return bad(n, &format!("must be at most {max}, got {v}"));
            }
        }
        for (n, v) in [
            ("initial_shrinkage", self.initial_shrinkage),
            ("shrinkage_rate", self.shrinkage_rate),
            ("shrinkage_noise", self.shrinkage_noise),
            ("stress_noise", self.stress_noise),
        ] {
            if !(v.abs() <= MAX_AMOUNT) {
                return bad(
                    n,
                    &format!("must be at most {MAX_AMOUNT:e} in size, got {v}"),
                );
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_follow_table_8_1() {
        let p = Params::default();
        assert_eq!(
            (
                p.toughness,
                p.iterations,
                p.cracks_per_iteration,
                p.relax_steps
            ),
            (0.5, 200, 3, 5)
        );
        assert_eq!(
            (
                p.relax_rate,
                p.initial_shrinkage,
                p.shrinkage_rate,
                p.propagation
            ),
            (0.01, 0.1, 0.0, 0.5)
        );
        assert_eq!((p.shrinkage_noise, p.stress_noise), (0.0, 0.0));
    }

    #[test]
    fn unknown_and_invalid_are_refused() {
        let mut p = Params::default();
        match p.set("tougness", 1.0) {
            Err(ParamError::Unknown {
                nearest: Some("toughness"),
                ..
            }) => {}
            other => panic!("{other:?}"),
        }
        assert!(p.set("iterations", -1.0).is_err());
        assert!(p.set("iterations", 2.5).is_err());
        p.set("propagation", 1.5).unwrap();
        assert!(p.validate().unwrap_err().to_string().contains("[0, 1]"));
        let mut p = Params::default();
        p.set("relax_rate", 0.0).unwrap();
        assert!(p.validate().is_err());
    }
}
