//! gamenav's native Python module, `gamenav._native`: a thin binding over the `gamenav`
//! library (the Python package `gamenav` re-exports it and adds the environments).
//!
//! Nothing panics across the boundary: every error of the library is a Python exception
//! carrying the command line's text (errors.rs), and a panic inside a call is PyO3's
//! `PanicException`.

mod arrays;
mod env;
mod errors;
mod observe;
mod sim;
mod world;

use std::path::PathBuf;
use std::time::Duration;

use gamenav::eval::{self, Config, Plan};
use gamenav::sim::StopToken;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use errors::error;

/// Evaluates `methods` (names; None: the paper's configurations, as `gamenav eval`) at
/// each sensor `noise` over `runs` randomised instances of each of `worlds`, in parallel
/// on `jobs` threads (None: one per core), sweeping `settings` (`"controller.tau=0.6,0.7"`,
/// the `eval --set` syntax), into the directory `out`: runs.csv, contacts.csv, curves,
/// summary.md and figures, as `gamenav eval` writes them. `resume` continues an
/// interrupted evaluation there; `force` writes into a directory that holds other files.
/// Ctrl-C stops it (the files then describe the finished runs, and `resume=True`
/// continues) and raises `KeyboardInterrupt`. Returns `out`.
#[pyfunction]
#[pyo3(signature = (worlds, methods=None, runs=100, out="eval".into(), jobs=None,
                    settings=None, noise=None, gap_every=eval::GAP_EVERY, resume=false,
                    force=false, record_failures=false))]
#[allow(clippy::too_many_arguments)]
fn evaluate(
    py: Python<'_>,
    worlds: Vec<PathBuf>,
    methods: Option<Vec<String>>,
    runs: u64,
    out: PathBuf,
    jobs: Option<usize>,
    settings: Option<Vec<String>>,
    noise: Option<Vec<f64>>,
    gap_every: u64,
    resume: bool,
    force: bool,
    record_failures: bool,
) -> PyResult<PathBuf> {
    if worlds.is_empty() {
        return Err(PyValueError::new_err(
            "worlds: name at least one world file",
        ));
    }
    if runs == 0 || gap_every == 0 {
        return Err(PyValueError::new_err("runs and gap_every: at least 1"));
    }
    let configs = match (methods, noise) {
        (None, None) => eval::paper_configs(),
        (methods, noise) => {
            let methods = match methods {
                Some(m) => m,
                None => gamenav::controller::Method::ALL
                    .iter()
                    .map(|m| m.name().to_owned())
                    .collect(),
            };
            let noise = noise.unwrap_or_else(|| vec![0.0]);
            let mut c = Vec::new();
            for m in &methods {
                let method = gamenav::controller::Method::parse(m)
                    .ok_or_else(|| PyValueError::new_err(format!("unknown method {m:?}")))?;
                for &x in &noise {
                    if !(x.is_finite() && x >= 0.0) {
                        return Err(PyValueError::new_err(format!("noise {x}: at least 0")));
                    }
                    c.push(Config::method(method, x));
                }
            }
            c
        }
    };
    let settings = settings
        .unwrap_or_default()
        .iter()
        .map(|s| s.parse::<gamenav::world::set::Setting>())
        .collect::<Result<Vec<_>, String>>()
        .map_err(errors::WorldError::new_err)?;
    let mut plan = Plan::new(worlds, configs, runs);
    plan.settings = settings;
    plan.gap_every = gap_every;
    let stop = StopToken::new();
    let mut opts = eval::Options::new(plan, out.clone());
    if let Some(j) = jobs {
        opts.jobs = j.max(1);
    }
    opts.resume = resume;
    opts.force = force;
    opts.record_failures = record_failures;
    opts.stop = Some(stop.clone());
    // On another thread, so that this one (Python's main thread) sees Ctrl-C.
    let mut interrupt = None;
    let opts_ref = &opts;
    let result = watch_signals(py, &stop, &mut interrupt, move || eval::evaluate(opts_ref));
    result
        .map_err(|_| errors::GamenavError::new_err("the evaluation panicked"))?
        .map_err(error)?;
    if let Some(e) = interrupt {
        return Err(e);
    }
    Ok(out)
}

/// Runs `work` on another thread while this one, Python's main thread (which alone sees
/// signals), checks for Ctrl-C every 50 ms: the first one stops `stop` (the work ends at
/// its next step) and is kept in `interrupt`, to be raised once the work has returned.
/// `Err` if the work panicked.
pub(crate) fn watch_signals<T: Send>(
    py: Python<'_>,
    stop: &StopToken,
    interrupt: &mut Option<PyErr>,
    work: impl FnOnce() -> T + Send,
) -> Result<T, ()> {
    let main = std::thread::current();
    std::thread::scope(|s| {
        let worker = s.spawn(move || {
            let r = work();
            main.unpark();
            r
        });
        while !worker.is_finished() {
            py.detach(|| std::thread::park_timeout(Duration::from_millis(50)));
            if interrupt.is_none()
                && let Err(e) = py.check_signals()
            {
                *interrupt = Some(e);
                stop.stop();
            }
        }
        py.detach(|| worker.join()).map_err(|_| ())
    })
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add(
        "METHODS",
        gamenav::controller::Method::ALL.map(|m| m.name()).to_vec(),
    )?;
    m.add("WorldError", py.get_type::<errors::WorldError>())?;
    m.add("ActionError", py.get_type::<errors::ActionError>())?;
    m.add("GamenavError", py.get_type::<errors::GamenavError>())?;
    m.add_class::<world::PyWorld>()?;
    m.add_class::<sim::PySimulation>()?;
    m.add_class::<sim::PyRunSummary>()?;
    m.add_class::<sim::PyFrame>()?;
    m.add_class::<env::PyTeamEnv>()?;
    m.add_class::<env::PyVectorEnv>()?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    Ok(())
}
