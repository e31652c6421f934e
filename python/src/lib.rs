//! `navworld._core`: the Rust side of the Python package. It builds a world from the
//! package's keyword arguments (as `section.key=value` settings, with the world's own type and
//! range checks), and offers one environment copy (`Env`) and a batch of copies stepped on Rust
//! threads with the GIL released (`Batch`), both writing the same bytes the Rust environment
//! shows. Every failure reaches Python as an exception naming the argument; a panic is caught
//! at the boundary and becomes a `RuntimeError` rather than ending the interpreter.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Arc;

use navworld::config::WorldConfig;
use navworld::env::batch::{Batch as RustBatch, ObsWriter, Slots, StepInfo};
use navworld::env::{episodes, EnvSettings, NavEnv, Observation, Split, World as RustWorld};
use navworld::map::Action;
use numpy::{PyArray1, PyArray2, PyArray3, PyArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

/// Runs `f`, turning a panic into a `RuntimeError` (a last resort: arguments are checked first).
fn guarded<T>(what: &str, f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let msg = p.downcast_ref::<String>().cloned().or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string())).unwrap_or_default();
            Err(PyRuntimeError::new_err(format!("{what} failed inside the world: {msg}")))
        }
    }
}

fn split_of(name: &str) -> PyResult<Split> {
    match name {
        "train" => Ok(Split::TRAIN),
        "unseen_conditions" => Ok(Split::UNSEEN_CONDITIONS),
        "unseen_goals" => Ok(Split::UNSEEN_GOALS),
        _ => Err(PyValueError::new_err(format!("split: expected \"train\", \"unseen_conditions\" or \"unseen_goals\", got {name:?}"))),
    }
}

fn action_of(a: i64) -> PyResult<Action> {
    usize::try_from(a).ok().and_then(Action::from_index).ok_or_else(|| PyValueError::new_err(format!("action: expected 0 (left), 1 (straight) or 2 (right), got {a}")))
}

/// A loaded world: map, views, appearance, rewards and the observation size.
#[pyclass(module = "navworld._core", frozen)]
struct World {
    world: Arc<RustWorld>,
    settings: EnvSettings,
    writer: ObsWriter,
    cfg: WorldConfig,
}

#[pymethods]
impl World {
    /// `settings`: (argument name, dotted key, TOML value) triples applied over the defaults of
    /// configs/default.toml; `downsample` 1 shows whole views, more the pooled network input.
    #[new]
    fn new(py: Python<'_>, settings: Vec<(String, String, String)>, downsample: u32) -> PyResult<World> {
        let mut cfg = WorldConfig::default_config();
        for (arg, key, value) in &settings {
            cfg.set(&format!("{key}={value}")).map_err(|e| PyValueError::new_err(format!("{arg}: {}", strip_key(&e.to_string(), key))))?;
        }
        cfg.validate().map_err(|(key, msg)| {
            let arg = settings.iter().find(|s| s.1 == key).map_or(key, |s| s.0.as_str());
            PyValueError::new_err(format!("{arg}: {msg}"))
        })?;
        let (h, w) = (cfg.env.image_height, cfg.env.image_width);
        let most = h.min(w) / 8;
        if downsample < 1 || downsample > most.max(1) {
            return Err(PyValueError::new_err(format!("downsample: must be 1..={} for {h}x{w} views, got {downsample}", most.max(1))));
        }
        // `render.resolution = "auto"` follows the observation's downsample.
        let cfg = cfg.for_downsample(downsample);
        let c = cfg.clone();
        let world = py.detach(move || guarded("loading the world", || RustWorld::from_config(&c).map_err(|e| PyValueError::new_err(format!("map: {e}")))))?;
        let writer = ObsWriter::new(&world, downsample);
        Ok(World { settings: EnvSettings::from_config(&cfg), world: Arc::new(world), writer, cfg })
    }

    /// (height, width) of an observed view.
    #[getter]
    fn obs_shape(&self) -> (usize, usize) {
        (self.writer.shape.net_height(), self.writer.shape.net_width())
    }
    #[getter]
    fn nodes(&self) -> usize {
        self.world.map.len()
    }
    #[getter]
    fn pairs(&self) -> usize {
        self.world.pairs.len()
    }
    #[getter]
    fn run_seed(&self) -> u64 {
        self.cfg.seed
    }
    #[getter]
    fn max_episode_steps(&self) -> u32 {
        self.settings.max_episode_steps
    }
    #[getter]
    fn reward_range(&self) -> (f32, f32) {
        let s = self.settings;
        let lo = (s.step_reward + s.offroad_reward).min(s.step_reward).min(s.step_reward + s.goal_reward);
        let hi = (s.step_reward + s.goal_reward).max(s.step_reward).max(s.step_reward + s.offroad_reward);
        (lo, hi)
    }
    /// The success rule in words.
    #[getter]
    fn success_rule(&self) -> String {
        self.settings.success.describe()
    }
    /// Goal nodes held out of training (the unseen-goal test's goals).
    #[getter]
    fn held_out_goals(&self) -> Vec<usize> {
        self.world.held_out_goals.iter().enumerate().filter(|g| *g.1).map(|g| g.0).collect()
    }
    /// The map's summary line.
    fn summary(&self) -> String {
        self.world.summary()
    }
}

/// `section.key`'s own name in a setting error is replaced by the argument's.
fn strip_key(msg: &str, key: &str) -> String {
    msg.replace(&format!("`{key}`: "), "")
}

type Info = (u32, u32, u32, u32, u8, bool);

fn info_tuple(i: StepInfo) -> Info {
    (i.node, i.goal, i.shortest, i.steps, i.outcome, i.success)
}

/// One environment copy.
#[pyclass(module = "navworld._core")]
struct Env {
    env: NavEnv,
    world: Py<World>,
    done: bool,
}

impl Env {
    fn views<'py>(&self, py: Python<'py>, o: &Observation) -> PyResult<(Bound<'py, PyArray2<u8>>, Bound<'py, PyArray2<u8>>)> {
        let w = self.world.get();
        let (h, wd) = (w.writer.shape.net_height(), w.writer.shape.net_width());
        let (mut view, mut goal) = (vec![0u8; h * wd], vec![0u8; h * wd]);
        w.writer.write_obs(o, &mut view, &mut goal);
        Ok((PyArray1::from_vec(py, view).reshape([h, wd])?, PyArray1::from_vec(py, goal).reshape([h, wd])?))
    }
}

#[pymethods]
impl Env {
    /// A copy seeded `seed` drawing the conditions and goals of `split`.
    #[new]
    fn new(world: Py<World>, seed: u64, split: &str) -> PyResult<Env> {
        let split = split_of(split)?;
        let w = world.get();
        Ok(Env { env: NavEnv::with_split(w.world.clone(), w.settings, seed, split), world, done: true })
    }

    /// The copies of an evaluation seeded `seed` (one per episode, each to be reset with no seed),
    /// as the Rust agent's evaluation makes them.
    #[staticmethod]
    fn eval_envs(py: Python<'_>, world: Py<World>, seed: u64, episodes: u32, split: &str) -> PyResult<Vec<Env>> {
        let split = split_of(split)?;
        let w = world.get();
        let envs = episodes::eval_envs(&w.world, w.settings, seed, episodes, split);
        Ok(envs.into_iter().map(|env| Env { env, world: world.clone_ref(py), done: true }).collect())
    }

    /// Starts an episode; a seed re-seeds the copy's draw. (view, goal, info).
    #[pyo3(signature = (seed=None))]
    fn reset<'py>(&mut self, py: Python<'py>, seed: Option<u64>) -> PyResult<(Bound<'py, PyArray2<u8>>, Bound<'py, PyArray2<u8>>, Info)> {
        let o = guarded("reset", || Ok(self.env.reset(seed)))?;
        self.done = false;
        let (v, g) = self.views(py, &o)?;
        Ok((v, g, info_tuple(StepInfo::of_reset(&self.env, &o))))
    }

    /// One action: (view, goal, reward, terminated, truncated, info).
    #[allow(clippy::type_complexity)]
    fn step<'py>(&mut self, py: Python<'py>, action: i64) -> PyResult<(Bound<'py, PyArray2<u8>>, Bound<'py, PyArray2<u8>>, f64, bool, bool, Info)> {
        let a = action_of(action)?;
        if self.done {
            return Err(PyRuntimeError::new_err("step() after the episode ended (or before the first reset): call reset()"));
        }
        let st = guarded("step", || Ok(self.env.step(a)))?;
        self.done = st.terminated || st.truncated;
        let (v, g) = self.views(py, &st.obs)?;
        Ok((v, g, st.reward as f64, st.terminated, st.truncated, info_tuple(StepInfo::of_step(&self.env, &st))))
    }
}

/// N copies stepped on Rust threads, writing into numpy arrays the batch owns.
///
/// The batch allocates its output arrays once and hands them to Python (`buffers`); each step
/// writes into them. Owning them is what keeps a step's call short: no argument arrays to check
/// for shape, contiguity, writability and aliasing on every call.
#[pyclass(module = "navworld._core")]
struct Batch {
    batch: RustBatch,
    info: Vec<StepInfo>,
    out: Out,
}

/// The batch's output arrays: C-contiguous, writable, distinct, never resized (the batch holds
/// a reference, so numpy refuses to resize them in place).
struct Out {
    views: Py<PyArray3<u8>>,
    goals: Py<PyArray3<u8>>,
    rewards: Py<PyArray1<f64>>,
    terminated: Py<PyArray1<bool>>,
    truncated: Py<PyArray1<bool>>,
    info: Py<PyArray2<i64>>,
    success: Py<PyArray1<bool>>,
}

impl Batch {
    fn run(&mut self, py: Python<'_>, f: impl FnOnce(&mut RustBatch, Slots<'_>) + Send) -> PyResult<()> {
        let n = self.batch.len();
        let o = &self.out;
        let (views, goals, rewards) = (o.views.bind(py), o.goals.bind(py), o.rewards.bind(py));
        let (terminated, truncated, info_out, success) = (o.terminated.bind(py), o.truncated.bind(py), o.info.bind(py), o.success.bind(py));
        let err = |what: &str| PyRuntimeError::new_err(format!("the batch's {what} array is no longer C-contiguous"));
        // SAFETY: the arrays were made by `Batch::new`, C-contiguous and pairwise distinct, and
        // stay alive (held by the batch and bound here) until the step returns. Python code can
        // read them while the GIL is released, as with any buffer a native step fills.
        let (views, goals, rewards, terminated, truncated, info_out, success) = unsafe {
            (
                views.as_slice_mut().map_err(|_| err("views"))?,
                goals.as_slice_mut().map_err(|_| err("goals"))?,
                rewards.as_slice_mut().map_err(|_| err("rewards"))?,
                terminated.as_slice_mut().map_err(|_| err("terminated"))?,
                truncated.as_slice_mut().map_err(|_| err("truncated"))?,
                info_out.as_slice_mut().map_err(|_| err("info"))?,
                success.as_slice_mut().map_err(|_| err("success"))?,
            )
        };
        let (batch, info) = (&mut self.batch, &mut self.info);
        py.detach(|| {
            guarded("the batch step", || {
                f(batch, Slots { views, goals, rewards, terminated, truncated, info });
                // One row per field (node, goal, shortest, steps, outcome), so that each is a
                // contiguous array on the Python side.
                let fields: [fn(&StepInfo) -> i64; 5] = [|i| i.node as i64, |i| i.goal as i64, |i| i.shortest as i64, |i| i.steps as i64, |i| i.outcome as i64];
                for (row, field) in info_out.chunks_exact_mut(n).zip(fields) {
                    for (o, i) in row.iter_mut().zip(info.iter()) {
                        *o = field(i);
                    }
                }
                for (o, i) in success.iter_mut().zip(info.iter()) {
                    *o = i.success;
                }
                Ok(())
            })
        })
    }
}

#[pymethods]
impl Batch {
    /// Copy i is seeded `seeds[i]` and draws from `split`; `threads` step them (1..=len(seeds)).
    #[new]
    fn new(py: Python<'_>, world: Py<World>, seeds: Vec<u64>, split: &str, threads: usize) -> PyResult<Batch> {
        let split = split_of(split)?;
        if seeds.is_empty() {
            return Err(PyValueError::new_err("num_envs: expected at least 1 copy"));
        }
        if threads == 0 {
            return Err(PyValueError::new_err("num_threads: expected at least 1"));
        }
        let w = world.get();
        let envs = seeds.iter().map(|&s| NavEnv::with_split(w.world.clone(), w.settings, s, split)).collect::<Vec<_>>();
        let n = envs.len();
        let (h, wd) = (w.writer.shape.net_height(), w.writer.shape.net_width());
        let out = Out {
            views: PyArray3::zeros(py, [n, h, wd], false).unbind(),
            goals: PyArray3::zeros(py, [n, h, wd], false).unbind(),
            rewards: PyArray1::zeros(py, n, false).unbind(),
            terminated: PyArray1::zeros(py, n, false).unbind(),
            truncated: PyArray1::zeros(py, n, false).unbind(),
            info: PyArray2::zeros(py, [5, n], false).unbind(),
            success: PyArray1::zeros(py, n, false).unbind(),
        };
        Ok(Batch { batch: RustBatch::new(envs, w.writer.clone(), threads), info: vec![StepInfo::default(); n], out })
    }

    /// The arrays every reset and step writes: (views, goals, rewards, terminated, truncated,
    /// info rows node/goal/shortest/steps/outcome, success).
    #[allow(clippy::type_complexity)]
    fn buffers<'py>(
        &self,
        py: Python<'py>,
    ) -> (Bound<'py, PyArray3<u8>>, Bound<'py, PyArray3<u8>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<bool>>, Bound<'py, PyArray1<bool>>, Bound<'py, PyArray2<i64>>, Bound<'py, PyArray1<bool>>)
    {
        let o = &self.out;
        (o.views.bind(py).clone(), o.goals.bind(py).clone(), o.rewards.bind(py).clone(), o.terminated.bind(py).clone(), o.truncated.bind(py).clone(), o.info.bind(py).clone(), o.success.bind(py).clone())
    }

    fn reset(&mut self, py: Python<'_>, seeds: Vec<Option<u64>>) -> PyResult<()> {
        if seeds.len() != self.batch.len() {
            return Err(PyValueError::new_err(format!("seed: expected {} seeds (or None), got {}", self.batch.len(), seeds.len())));
        }
        self.run(py, move |b, s| b.reset(&seeds, s))
    }

    /// `actions`: a C-contiguous int64 array of one action per copy.
    fn step(&mut self, py: Python<'_>, actions: &Bound<'_, PyAny>) -> PyResult<()> {
        let expected = || PyValueError::new_err(format!("actions: expected a C-contiguous int64 array of {} actions", self.batch.len()));
        let a = actions.cast::<PyArray1<i64>>().map_err(|_| expected())?;
        // SAFETY: read once, here, with the GIL held; the actions are copied before it is released.
        let a = unsafe { a.as_slice() }.map_err(|_| expected())?;
        if a.len() != self.batch.len() {
            return Err(PyValueError::new_err(format!("actions: expected {} actions, got {}", self.batch.len(), a.len())));
        }
        let acts = a.iter().map(|&x| action_of(x)).collect::<PyResult<Vec<_>>>()?;
        self.run(py, move |b, s| b.step(&acts, s))
    }

    fn __len__(&self) -> usize {
        self.batch.len()
    }
}

/// The seed of an evaluation of a run seeded `run_seed` (`salt`: the training-episode count, or `test_salt()`).
#[pyfunction]
fn eval_seed(run_seed: u64, salt: u64) -> u64 {
    episodes::eval_seed(run_seed, salt)
}

/// The salt of the final test episodes.
#[pyfunction]
fn test_salt() -> u64 {
    episodes::test_salt()
}

/// xxh3 of a view's bytes, as the Rust side hashes views.
#[pyfunction]
fn view_hash(data: &[u8]) -> u64 {
    navworld::hash::view_hash(data)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<World>()?;
    m.add_class::<Env>()?;
    m.add_class::<Batch>()?;
    m.add_function(wrap_pyfunction!(eval_seed, m)?)?;
    m.add_function(wrap_pyfunction!(test_salt, m)?)?;
    m.add_function(wrap_pyfunction!(view_hash, m)?)?;
    Ok(())
}
