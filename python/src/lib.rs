//! `cf_scan._cf_scan`: the Python bindings of the cf-scan library (PyO3, abi3).
//!
//! Tables cross the boundary as Arrow record batches through the Arrow C stream interface
//! (`arrow-pyarrow`): a `pyarrow.Table` (or anything with `__arrow_c_stream__`: polars, DuckDB
//! relations, ...) comes in without a copy through Python objects, and results go out as
//! `pyarrow.Table`s built on the Rust buffers. Every call runs the same library stage as the
//! CLI (the same functions, the same defaults as the CLI's flags), with the GIL released.
//! The Python-facing API (argument checks, paths, dict results) is `cf_scan/__init__.py`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow::array::{ArrayRef, Float64Array, RecordBatch, StringArray, UInt64Array};
use arrow::datatypes::{DataType, Field, Schema};
use arrow_pyarrow::{PyArrowType, Table};
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use cf_scan::features::WindowSpec;
use cf_scan::histogram::{HistogramSet, Scale};
use cf_scan::ingest::{IngestOptions, read_input, resolve as resolve_inputs};
use cf_scan::intensity::table::{scores_batch, scores_schema};
use cf_scan::intensity::{JsMethod, Scorer, Which};
use cf_scan::model::{FitOptions, GmrModel, PairReservoir, train};
use cf_scan::pairs::{Rules, batches_to_pairs, frame_schema, pairs_to_batch};
use cf_scan::sample::Per;
use cf_scan::scan::{
    BinOptions, By, ModelSource, Quiet, ReviewChoice, ScanOptions, Shard, merge_histograms,
    merge_parts, scan_shard as shard_scan, score_pairs,
};

pyo3::create_exception!(
    _cf_scan,
    CfScanError,
    PyException,
    "An error of cf-scan: bad input (naming the file and what is wrong), a bad setting, or a failed write."
);

fn err(e: cf_scan::Error) -> PyErr {
    CfScanError::new_err(e.to_string())
}

fn table(batches: Vec<RecordBatch>, schema: Arc<Schema>) -> PyResult<PyArrowType<Table>> {
    Table::try_new(batches, schema)
        .map(PyArrowType)
        .map_err(|e| CfScanError::new_err(e.to_string()))
}

fn rules(name: &str) -> PyResult<Rules> {
    match name {
        "corrected" => Ok(Rules::Corrected),
        "historical" => Ok(Rules::Historical),
        r => Err(CfScanError::new_err(format!(
            "rules: `{r}`, expected corrected or historical"
        ))),
    }
}

fn ingest(rate_hz: f64, min_duration_s: f64, rules_name: &str) -> PyResult<IngestOptions> {
    let mut o = IngestOptions::default();
    o.extract.rate_hz = rate_hz;
    o.extract.min_duration_s = min_duration_s;
    o.extract.rules = rules(rules_name)?;
    Ok(o)
}

/// The inputs as a scan resolves `paths` (command-line order, directories' files sorted by
/// name): their main files. Input `i` of this list is shard `i mod N`'s.
#[pyfunction]
fn resolve(py: Python<'_>, paths: Vec<PathBuf>) -> PyResult<Vec<String>> {
    py.detach(|| resolve_inputs(&paths))
        .map(|r| {
            r.inputs
                .iter()
                .map(|i| i.path().display().to_string())
                .collect()
        })
        .map_err(err)
}

/// Reads the inputs (highD directories or tracks files, pair tables, frame tables, fleet
/// logs) into one table of the frame schema (`schemas/frames.md`), one batch per input.
#[pyfunction]
#[pyo3(signature = (paths, rate_hz = 5.0, min_duration_s = 20.0, rules = "corrected"))]
fn read_pairs(
    py: Python<'_>,
    paths: Vec<PathBuf>,
    rate_hz: f64,
    min_duration_s: f64,
    rules: &str,
) -> PyResult<PyArrowType<Table>> {
    let opts = ingest(rate_hz, min_duration_s, rules)?;
    let batches = py
        .detach(|| -> cf_scan::Result<Vec<RecordBatch>> {
            let resolved = resolve_inputs(&paths)?;
            let mut out = Vec::new();
            for input in &resolved.inputs {
                let r = read_input(input, &opts)?;
                if !r.pairs.is_empty() {
                    out.push(pairs_to_batch(&r.pairs));
                }
            }
            Ok(out)
        })
        .map_err(err)?;
    table(batches, frame_schema())
}

fn pairs_of(frames: Table) -> cf_scan::Result<Vec<cf_scan::pairs::Pair>> {
    let (batches, _) = frames.into_inner();
    batches_to_pairs(&batches, Path::new("<table>"))
}

/// The intensity model (`schemas/gmr-model.schema.json`).
#[pyclass(frozen, module = "cf_scan")]
struct Model {
    inner: GmrModel,
}

#[pymethods]
impl Model {
    /// Reads a model file written by `cf-scan fit` or `Model.save`.
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<Model> {
        py.detach(|| GmrModel::read(&path))
            .map(|inner| Model { inner })
            .map_err(err)
    }

    /// Fits the model on the pairs of a frame table as `cf-scan fit` does (the same defaults):
    /// `train_pairs` pairs chosen with `seed` (0: all), K = `components`, `n_init` k-means++
    /// restarts. `inputs` are recorded in the provenance.
    #[staticmethod]
    #[pyo3(signature = (frames, components = 6, train_pairs = 200, seed = 0, n_init = 3, max_iter = 300, tol = 1e-4, reg_covar = 1e-6, history = 5, future = 3, rate_hz = 5.0, inputs = None))]
    #[allow(clippy::too_many_arguments)]
    fn fit(
        py: Python<'_>,
        frames: PyArrowType<Table>,
        components: usize,
        train_pairs: usize,
        seed: u64,
        n_init: usize,
        max_iter: usize,
        tol: f64,
        reg_covar: f64,
        history: usize,
        future: usize,
        rate_hz: f64,
        inputs: Option<Vec<String>>,
    ) -> PyResult<Model> {
        let spec = WindowSpec { history, future };
        let base = FitOptions {
            components: 1,
            n_init: n_init.max(1),
            max_iter,
            tol,
            reg_covar,
            seed,
        };
        let inputs = inputs.unwrap_or_else(|| vec!["pyarrow.Table".into()]);
        let frames = frames.0;
        py.detach(move || -> cf_scan::Result<GmrModel> {
            let pairs = pairs_of(frames)?;
            let dt = 1.0 / rate_hz;
            let mut reservoir = PairReservoir::new(train_pairs, spec, dt, seed);
            pairs.iter().for_each(|p| reservoir.offer(p));
            let chosen = reservoir.into_pairs();
            let (m, _) = train(&chosen, spec, dt, &base, &[components], &inputs)?;
            Ok(m)
        })
        .map(|inner| Model { inner })
        .map_err(err)
    }

    /// Writes the model file.
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.detach(|| self.inner.write(&path)).map_err(err)
    }

    /// The model file's JSON.
    fn to_json(&self) -> PyResult<String> {
        serde_json::to_string_pretty(&self.inner).map_err(|e| CfScanError::new_err(e.to_string()))
    }

    /// Mixture components.
    #[getter]
    fn components(&self) -> usize {
        self.inner.weights.len()
    }

    /// Sample spacing of the windows, s.
    #[getter]
    fn dt_s(&self) -> f64 {
        self.inner.dt_s
    }

    /// Scores every frame of a frame table as `cf-scan score` does: a table of the scores
    /// schema (`schemas/scores.md`: pair_id, frame, t_s, js nats, w2 m/s²), pairs in table order.
    #[pyo3(signature = (frames, js = true, w2 = true))]
    fn score(
        &self,
        py: Python<'_>,
        frames: PyArrowType<Table>,
        js: bool,
        w2: bool,
    ) -> PyResult<PyArrowType<Table>> {
        if !js && !w2 {
            return Err(CfScanError::new_err("score: at least one of js and w2"));
        }
        let model = &self.inner;
        let frames = frames.0;
        let batch = py
            .detach(move || -> cf_scan::Result<RecordBatch> {
                let pairs = pairs_of(frames)?;
                let spec = model.spec();
                let scorer = Scorer::for_model(model, JsMethod::default())?;
                let res = score_pairs(
                    &scorer,
                    &pairs,
                    &spec,
                    model.dt_s,
                    Which { js, w2 },
                    false,
                    &Quiet,
                );
                Ok(scores_batch(&res, spec.cond_dim(), false))
            })
            .map_err(err)?;
        table(vec![batch], scores_schema(false))
    }

    fn __repr__(&self) -> String {
        format!(
            "cf_scan.Model(K={}, history={}, future={}, dt_s={})",
            self.inner.weights.len(),
            self.inner.history_steps,
            self.inner.future_steps,
            self.inner.dt_s
        )
    }
}

/// Settings of a scan with the CLI's defaults (`cf-scan scan --help`).
#[allow(clippy::too_many_arguments)]
fn scan_options(
    model: PathBuf,
    fractions: Vec<f64>,
    per: &str,
    by: &str,
    seed: u64,
    bins: usize,
    hist_scale: &str,
    review: &str,
    force: bool,
    rate_hz: f64,
    min_duration_s: f64,
    rules: &str,
) -> PyResult<ScanOptions> {
    let bad = |what: &str, v: &str, want: &str| {
        CfScanError::new_err(format!("{what}: `{v}`, expected {want}"))
    };
    Ok(ScanOptions {
        ingest: ingest(rate_hz, min_duration_s, rules)?,
        model: ModelSource::File(model),
        js: JsMethod::default(),
        fractions,
        per: match per {
            "pair" => Per::Pair,
            "population" => Per::Population,
            v => return Err(bad("per", v, "pair or population")),
        },
        by: match by {
            "js" => By::Js,
            "w2" => By::W2,
            v => return Err(bad("by", v, "js or w2")),
        },
        seed,
        bins: BinOptions {
            bins,
            scale: match hist_scale {
                "linear" => Scale::Linear,
                "log" => Scale::Log,
                v => return Err(bad("hist_scale", v, "linear or log")),
            },
            ..BinOptions::default()
        },
        review: match review.trim() {
            "all" => ReviewChoice::All,
            n => ReviewChoice::TopAndRandom(
                n.parse().map_err(|_| bad("review", n, "a number or all"))?,
            ),
        },
        review_exclude_flagged: false,
        force,
    })
}

/// Shard `index` of `count` of a scan of `inputs` under the model file `model`, its partial
/// directory written to `out` (`{shard}` becomes the index): `cf-scan scan --shard`.
#[pyfunction]
#[pyo3(signature = (inputs, index, count, model, out, fractions = vec![3.0, 10.0, 30.0], per = "pair", by = "js", seed = 0, bins = 100, hist_scale = "linear", review = "20", force = false, rate_hz = 5.0, min_duration_s = 20.0, rules = "corrected"))]
#[allow(clippy::too_many_arguments)]
fn scan_shard<'py>(
    py: Python<'py>,
    inputs: Vec<PathBuf>,
    index: usize,
    count: usize,
    model: PathBuf,
    out: PathBuf,
    fractions: Vec<f64>,
    per: &str,
    by: &str,
    seed: u64,
    bins: usize,
    hist_scale: &str,
    review: &str,
    force: bool,
    rate_hz: f64,
    min_duration_s: f64,
    rules: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let opts = scan_options(
        model,
        fractions,
        per,
        by,
        seed,
        bins,
        hist_scale,
        review,
        force,
        rate_hz,
        min_duration_s,
        rules,
    )?;
    let shard = Shard::new(index, count).map_err(err)?;
    let r = py
        .detach(|| shard_scan(&inputs, shard, &out, &opts, &Quiet))
        .map_err(err)?;
    let d = PyDict::new(py);
    d.set_item("shard", r.shard.index)?;
    d.set_item("count", r.shard.count)?;
    d.set_item("dir", r.dir.display().to_string())?;
    d.set_item("inputs", r.inputs)?;
    d.set_item("run_inputs", r.run_inputs)?;
    d.set_item("pairs", r.pairs)?;
    d.set_item("frames", r.frames)?;
    d.set_item("failed", r.failed)?;
    Ok(d)
}

/// Merges the partial directories of every shard of one run into `out` (`cf-scan merge`);
/// returns `summary.json`'s text.
#[pyfunction]
#[pyo3(signature = (parts, out, force = false))]
fn merge(py: Python<'_>, parts: Vec<PathBuf>, out: PathBuf, force: bool) -> PyResult<String> {
    let r = py
        .detach(|| merge_parts(&parts, &out, force, &Quiet))
        .map_err(err)?;
    serde_json::to_string(&r.summary).map_err(|e| CfScanError::new_err(e.to_string()))
}

fn histogram_table(h: &HistogramSet) -> PyResult<PyArrowType<Table>> {
    let rows = h.long_rows();
    let text = |f: &dyn for<'a> Fn(&'a cf_scan::histogram::LongRow<'a>) -> &'a str| -> ArrayRef {
        Arc::new(StringArray::from(rows.iter().map(f).collect::<Vec<&str>>()))
    };
    let schema = Arc::new(Schema::new(vec![
        Field::new("score", DataType::Utf8, false),
        Field::new("unit", DataType::Utf8, false),
        Field::new("scale", DataType::Utf8, false),
        Field::new("level", DataType::Utf8, false),
        Field::new("source", DataType::Utf8, false),
        Field::new("recording", DataType::Utf8, false),
        Field::new("bin", DataType::Utf8, false),
        Field::new("lo", DataType::Float64, false),
        Field::new("hi", DataType::Float64, false),
        Field::new("count", DataType::UInt64, false),
    ]));
    let cols: Vec<ArrayRef> = vec![
        text(&|r| r.score),
        text(&|r| r.unit),
        text(&|r| r.scale),
        text(&|r| r.level),
        text(&|r| r.source),
        text(&|r| r.recording),
        text(&|r| r.bin.as_str()),
        Arc::new(Float64Array::from_iter_values(rows.iter().map(|r| r.lo))),
        Arc::new(Float64Array::from_iter_values(rows.iter().map(|r| r.hi))),
        Arc::new(UInt64Array::from_iter_values(rows.iter().map(|r| r.count))),
    ];
    let batch = RecordBatch::try_new(schema.clone(), cols)
        .map_err(|e| CfScanError::new_err(e.to_string()))?;
    table(vec![batch], schema)
}

/// The histogram counts of partial directories added up: the long-form table of
/// `histograms.csv` (`schemas/histograms.md`) over the inputs they hold.
#[pyfunction]
fn merge_histogram_parts(py: Python<'_>, parts: Vec<PathBuf>) -> PyResult<PyArrowType<Table>> {
    let h = py.detach(|| merge_histograms(&parts)).map_err(err)?;
    histogram_table(&h)
}

#[pymodule]
fn _cf_scan(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("CfScanError", m.py().get_type::<CfScanError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_class::<Model>()?;
    m.add_function(wrap_pyfunction!(resolve, m)?)?;
    m.add_function(wrap_pyfunction!(read_pairs, m)?)?;
    m.add_function(wrap_pyfunction!(scan_shard, m)?)?;
    m.add_function(wrap_pyfunction!(merge, m)?)?;
    m.add_function(wrap_pyfunction!(merge_histogram_parts, m)?)?;
    Ok(())
}
