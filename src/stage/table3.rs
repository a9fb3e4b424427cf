//! The paper's Table 3 ("results from analytical approach, FEA simulation and
//! experimental study") as a pure function of its rows, with the relative errors the
//! paper quotes in section 6.
//!
//! Each row holds the output at the maximum input (η1 = 350 µm), the output at the
//! minimum input (η1 = 0.5 µm) and the average reduction ratio. A relative error is
//! `|model − measured| / model`, where "model" is the reference row (analytical or
//! FEM) and "measured" the row compared with it.
//!
//! Which column gives the paper's figures (checked by hand, see the tests): the
//! **output at the maximum input**, with the model in the denominator:
//!
//! ```text
//! x vs analytical  |116.50 − 109.40| / 116.50 = 7.10 / 116.50 = 0.06094  → 6.1 %
//! y vs analytical  |116.50 − 112.20| / 116.50 = 4.30 / 116.50 = 0.03691  → 3.7 %
//! x vs FEM x       |111.53 − 109.40| / 111.53 = 2.13 / 111.53 = 0.01910  → 1.9 %
//! y vs FEM y       |113.05 − 112.20| / 113.05 = 0.85 / 113.05 = 0.00752  → 0.75 %
//! ```
//!
//! (The ratio column would give 5.1 %, 2.7 %, 1.6 %, 4.0 %, which the paper does not
//! quote.)
//!
//! **Equal spans.** A row says at which input it gives its outputs
//! (`input_at_max_um`, `input_at_min_um`): the model's maximum and minimum input for
//! the analytical and FEM rows, the run's own input stroke (and the resolution run's
//! input step) for a measurement. A measurement is compared with the model at its own
//! input: the static model is linear in the input, so the reference's output there
//! is `output · input_compared / input_reference`. A run over 311 µm of input is so
//! compared with the model's output at 311 µm, not at 350 µm (which would count the
//! shorter stroke as a model error of 11 %).

use serde::{Deserialize, Serialize};

/// One row of Table 3. Values are magnitudes (the output moves opposite to the input).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Table3Values {
    /// Output platform displacement at the maximum input, µm.
    pub output_at_max_um: f64,
    /// Output platform displacement at the minimum input, µm (a measurement has it only
    /// when a resolution run was made).
    pub output_at_min_um: Option<f64>,
    /// Average reduction ratio (output/input), dimensionless.
    pub ratio: f64,
    /// The input at which `output_at_max_um` holds, µm (`None`: not known, taken to
    /// be the reference's when compared).
    #[serde(default)]
    pub input_at_max_um: Option<f64>,
    /// The input at which `output_at_min_um` holds, µm (`None`: not known).
    #[serde(default)]
    pub input_at_min_um: Option<f64>,
}

/// The method a row comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// This program's analytical model (same for x and y).
    Analytical,
    /// Finite-element result, x-axis motion.
    FemX,
    /// Finite-element result, y-axis motion.
    FemY,
    /// Measurement, x-axis motion.
    MeasuredX,
    /// Measurement, y-axis motion.
    MeasuredY,
}

impl Method {
    /// The row label used by the paper.
    pub fn label(self) -> &'static str {
        match self {
            Method::Analytical => "Analytical (x, y)",
            Method::FemX => "FEM, x-axis motion",
            Method::FemY => "FEM, y-axis motion",
            Method::MeasuredX => "Measured, x-axis motion",
            Method::MeasuredY => "Measured, y-axis motion",
        }
    }
}

/// The inputs of Table 3: the analytical row and any of the others.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Table3Inputs {
    /// The analytical (model) row.
    pub analytical: Table3Values,
    /// FEM, x-axis motion, if known.
    pub fem_x: Option<Table3Values>,
    /// FEM, y-axis motion, if known.
    pub fem_y: Option<Table3Values>,
    /// Measured, x-axis motion, if known.
    pub measured_x: Option<Table3Values>,
    /// Measured, y-axis motion, if known.
    pub measured_y: Option<Table3Values>,
}

/// A labelled row of the table.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Table3Row {
    /// Where the row comes from.
    pub method: Method,
    /// Its values.
    #[serde(flatten)]
    pub values: Table3Values,
}

/// Relative errors of one row against a reference row, percent. `None` when the
/// reference value is zero or a value is not finite.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RelativeErrors {
    /// On the output at the maximum input (the column the paper quotes), %.
    pub output_at_max_percent: Option<f64>,
    /// On the output at the minimum input, %.
    pub output_at_min_percent: Option<f64>,
    /// On the average ratio, %.
    pub ratio_percent: Option<f64>,
}

/// One comparison: `|reference − compared| / reference` for every column, the
/// reference taken at the compared row's input (module docs: equal spans).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// The row being checked (a measurement, or FEM against the analytical model).
    pub compared: Method,
    /// The model row it is checked against (the denominator).
    pub reference: Method,
    /// The relative errors.
    pub errors: RelativeErrors,
    /// The input at which the "at max" column is compared, µm (the compared row's,
    /// else the reference's; `None` when neither says).
    #[serde(default)]
    pub at_max_input_um: Option<f64>,
    /// The reference's output at that input, µm (its `output_at_max_um` scaled
    /// linearly when the inputs differ).
    #[serde(default)]
    pub reference_at_max_um: Option<f64>,
    /// The input at which the "at min" column is compared, µm.
    #[serde(default)]
    pub at_min_input_um: Option<f64>,
    /// The reference's output at that input, µm.
    #[serde(default)]
    pub reference_at_min_um: Option<f64>,
}

/// Table 3 with its comparisons, ready to serialize as a JSON `table3` object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Table3 {
    /// The rows present, in the paper's order.
    pub rows: Vec<Table3Row>,
    /// Measurements against analytical and against FEM of the same axis, then FEM
    /// against analytical; only pairs whose both rows are present.
    pub comparisons: Vec<Comparison>,
}

/// `|model − other| / model` in percent; `None` for a zero or non-finite model value
/// or a non-finite other value.
pub fn relative_error_percent(model: f64, other: f64) -> Option<f64> {
    let e = (model - other).abs() / model.abs() * 100.0;
    (model != 0.0 && e.is_finite()).then_some(e)
}

/// The reference's output `out` (given at input `at`) at the compared row's input
/// `wanted`, by linearity; and the input it is compared at. Unscaled when either
/// input is unknown or the reference's is not a positive finite number.
pub fn at_input(out: f64, at: Option<f64>, wanted: Option<f64>) -> (f64, Option<f64>) {
    match (at, wanted) {
        (Some(a), Some(w)) if a > 0.0 && a.is_finite() && w.is_finite() => (out * w / a, Some(w)),
        (a, w) => (out, w.or(a)),
    }
}

fn compare(compared: Method, reference: Method, r: &Table3Values, o: &Table3Values) -> Comparison {
    let (ref_max, at_max) = at_input(r.output_at_max_um, r.input_at_max_um, o.input_at_max_um);
    let ref_min = r
        .output_at_min_um
        .map(|v| at_input(v, r.input_at_min_um, o.input_at_min_um));
    Comparison {
        compared,
        reference,
        errors: RelativeErrors {
            output_at_max_percent: relative_error_percent(ref_max, o.output_at_max_um),
            output_at_min_percent: ref_min
                .zip(o.output_at_min_um)
                .and_then(|((r, _), o)| relative_error_percent(r, o)),
            ratio_percent: relative_error_percent(r.ratio, o.ratio),
        },
        at_max_input_um: at_max,
        reference_at_max_um: Some(ref_max),
        at_min_input_um: ref_min
            .and_then(|(_, at)| at)
            .filter(|_| o.output_at_min_um.is_some()),
        reference_at_min_um: ref_min
            .map(|(v, _)| v)
            .filter(|_| o.output_at_min_um.is_some()),
    }
}

/// Builds Table 3 from its rows.
pub fn table3(inputs: &Table3Inputs) -> Table3 {
    let present: Vec<(Method, Table3Values)> = [
        (Method::Analytical, Some(inputs.analytical)),
        (Method::FemX, inputs.fem_x),
        (Method::FemY, inputs.fem_y),
        (Method::MeasuredX, inputs.measured_x),
        (Method::MeasuredY, inputs.measured_y),
    ]
    .into_iter()
    .filter_map(|(m, v)| v.map(|v| (m, v)))
    .collect();
    let rows = present
        .iter()
        .map(|&(method, values)| Table3Row { method, values })
        .collect();

    let pairs = [
        (Method::MeasuredX, Method::Analytical),
        (Method::MeasuredY, Method::Analytical),
        (Method::MeasuredX, Method::FemX),
        (Method::MeasuredY, Method::FemY),
        (Method::FemX, Method::Analytical),
        (Method::FemY, Method::Analytical),
    ];
    let get = |m: Method| present.iter().find(|(k, _)| *k == m).map(|(_, v)| *v);
    let comparisons = pairs
        .iter()
        .filter_map(|&(compared, reference)| {
            let (c, r) = (get(compared)?, get(reference)?);
            Some(compare(compared, reference, &r, &c))
        })
        .collect();
    Table3 { rows, comparisons }
}

impl Table3 {
    /// The comparison of `compared` against `reference`, if both rows were present.
    pub fn comparison(&self, compared: Method, reference: Method) -> Option<&Comparison> {
        self.comparisons
            .iter()
            .find(|c| c.compared == compared && c.reference == reference)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(max: f64, min: f64, ratio: f64) -> Table3Values {
        Table3Values {
            output_at_max_um: max,
            output_at_min_um: Some(min),
            ratio,
            input_at_max_um: None,
            input_at_min_um: None,
        }
    }

    /// A row given at inputs `max_in` and `min_in`, µm.
    fn at(values: Table3Values, max_in: f64, min_in: f64) -> Table3Values {
        Table3Values {
            input_at_max_um: Some(max_in),
            input_at_min_um: Some(min_in),
            ..values
        }
    }

    #[test]
    fn a_shorter_stroke_is_compared_with_the_model_at_that_stroke() {
        // The analytical model gives 115.29 µm at 350 µm and 0.165 µm at 0.5 µm; an
        // x run over 311 µm of input moved the output 101.5 µm, its resolution run
        // 0.16 µm per 0.5 µm step. By hand: the model at 311 µm is
        // 115.29 · 311/350 = 102.4434, so |102.4434 − 101.5| / 102.4434 = 0.92090 %,
        // not |115.29 − 101.5| / 115.29 = 11.96 %. At min the inputs are equal:
        // |0.165 − 0.16| / 0.165 = 3.03 %.
        let t = table3(&Table3Inputs {
            analytical: at(v(115.29, 0.165, 0.3294), 350.0, 0.5),
            fem_x: None,
            fem_y: None,
            measured_x: Some(at(v(101.5, 0.16, 0.3264), 311.0, 0.5)),
            measured_y: None,
        });
        let c = t.comparison(Method::MeasuredX, Method::Analytical).unwrap();
        let model_at = 115.29 * 311.0 / 350.0;
        assert!((c.reference_at_max_um.unwrap() - model_at).abs() < 1e-12);
        assert!((model_at - 102.4434).abs() < 1e-9);
        let e = c.errors.output_at_max_percent.unwrap();
        assert!((e - 0.920_899).abs() < 1e-5, "{e}");
        assert_eq!(c.at_max_input_um, Some(311.0));
        assert_eq!(c.at_min_input_um, Some(0.5));
        assert!((c.errors.output_at_min_percent.unwrap() - 3.030_303).abs() < 1e-5);
        // The ratio column is a ratio: never scaled.
        let r = c.errors.ratio_percent.unwrap();
        assert!((r - (0.3294f64 - 0.3264).abs() / 0.3294 * 100.0).abs() < 1e-12);
    }

    #[test]
    fn equal_or_unknown_inputs_compare_as_given() {
        // At equal inputs the reference is its own value; with an input unknown on
        // either side nothing is scaled (the paper's rows: the quoted figures).
        assert_eq!(
            at_input(115.0, Some(350.0), Some(350.0)),
            (115.0, Some(350.0))
        );
        assert_eq!(at_input(115.0, None, Some(311.0)), (115.0, Some(311.0)));
        assert_eq!(at_input(115.0, Some(350.0), None), (115.0, Some(350.0)));
        assert_eq!(
            at_input(115.0, Some(0.0), Some(311.0)),
            (115.0, Some(311.0))
        );
        assert_eq!(
            at_input(115.0, Some(350.0), Some(175.0)),
            (57.5, Some(175.0))
        );
    }

    fn paper() -> Table3Inputs {
        Table3Inputs {
            analytical: v(116.50, 0.162, 0.3294),
            fem_x: Some(v(111.53, 0.155, 0.3077)),
            fem_y: Some(v(113.05, 0.157, 0.3082)),
            measured_x: Some(v(109.40, 0.157, 0.3126)),
            measured_y: Some(v(112.20, 0.160, 0.3206)),
        }
    }

    #[test]
    fn reproduces_the_papers_error_figures() {
        // The quoted figures are on the output at the maximum input, model in the
        // denominator (hand arithmetic in the module docs):
        // 7.10/116.50 = 6.094 %, 4.30/116.50 = 3.691 %, 2.13/111.53 = 1.910 %,
        // 0.85/113.05 = 0.752 %.
        let t = table3(&paper());
        assert_eq!(t.rows.len(), 5);
        let at_max = |c, r| {
            t.comparison(c, r)
                .and_then(|c| c.errors.output_at_max_percent)
                .unwrap()
        };
        let x_a = at_max(Method::MeasuredX, Method::Analytical);
        let y_a = at_max(Method::MeasuredY, Method::Analytical);
        let x_f = at_max(Method::MeasuredX, Method::FemX);
        let y_f = at_max(Method::MeasuredY, Method::FemY);
        assert!((x_a - 6.0944).abs() < 1e-3, "{x_a}");
        assert!((y_a - 3.6910).abs() < 1e-3, "{y_a}");
        assert!((x_f - 1.9098).abs() < 1e-3, "{x_f}");
        assert!((y_f - 0.7519).abs() < 1e-3, "{y_f}");
        // Rounded as the paper prints them: 6.1 %, 3.7 %, 1.9 %, 0.75 %.
        assert_eq!(format!("{x_a:.1}"), "6.1");
        assert_eq!(format!("{y_a:.1}"), "3.7");
        assert_eq!(format!("{x_f:.1}"), "1.9");
        assert_eq!(format!("{y_f:.2}"), "0.75");
    }

    #[test]
    fn other_columns_do_not_give_the_papers_figures() {
        // Ratio column: |0.3294 − 0.3126|/0.3294 = 0.0168/0.3294 = 5.10 %, not 6.1 %;
        // min column: |0.162 − 0.157|/0.162 = 3.09 %.
        let t = table3(&paper());
        let c = t.comparison(Method::MeasuredX, Method::Analytical).unwrap();
        assert!((c.errors.ratio_percent.unwrap() - 5.1002).abs() < 1e-3);
        assert!((c.errors.output_at_min_percent.unwrap() - 3.0864).abs() < 1e-3);
    }

    #[test]
    fn missing_rows_give_no_comparisons() {
        let t = table3(&Table3Inputs {
            analytical: v(115.0, 0.165, 0.33),
            fem_x: Some(v(111.53, 0.155, 0.3077)),
            fem_y: None,
            measured_x: None,
            measured_y: None,
        });
        assert_eq!(t.rows.len(), 2);
        assert_eq!(t.comparisons.len(), 1);
        assert_eq!(t.comparisons[0].compared, Method::FemX);
        assert_eq!(t.comparisons[0].reference, Method::Analytical);
    }

    #[test]
    fn zero_reference_is_none_not_nan() {
        assert_eq!(relative_error_percent(0.0, 1.0), None);
        assert_eq!(relative_error_percent(1.0, f64::NAN), None);
        assert_eq!(relative_error_percent(2.0, 1.0), Some(50.0));
    }

    #[test]
    fn row_labels_are_the_papers() {
        // Table 3's row names as the paper prints them, one per method.
        let labels: Vec<&str> = table3(&paper())
            .rows
            .iter()
            .map(|r| r.method.label())
            .collect();
        assert_eq!(
            labels,
            [
                "Analytical (x, y)",
                "FEM, x-axis motion",
                "FEM, y-axis motion",
                "Measured, x-axis motion",
                "Measured, y-axis motion"
            ]
        );
    }

    #[test]
    fn serializes_snake_case() {
        let json = serde_json::to_value(table3(&paper())).unwrap();
        assert_eq!(json["rows"][1]["method"], "fem_x");
        assert_eq!(json["rows"][1]["output_at_max_um"], 111.53);
        assert!(json["comparisons"][0]["errors"]["output_at_max_percent"].is_number());
    }
}
