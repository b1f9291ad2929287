//! Thin PyO3 bindings: numpy arrays in and out, Rust errors as Python exceptions.
//! The contract is `python/crackle/_core.pyi`.

use crackle_core::sim::Inputs;
use crackle_core::{mesh::Mesh, params, Error, Params, Simulation as CoreSim};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList, PyType};

/// An exception of crackle's one error family (`crackle.base.errors`: `MeshError`,
/// `ParamError`, `InputError`, `SimulationError`, all `CrackleError`s), falling back to
/// ValueError / RuntimeError where the package is not importable (a bare `_core`).
fn crackle_err(class: &str, msg: String) -> PyErr {
    Python::with_gil(|py| {
        let cls = py
            .import_bound("crackle.base.errors")
            .and_then(|m| m.getattr(class))
            .and_then(|c| c.downcast_into::<PyType>().map_err(PyErr::from));
        match cls {
            Ok(c) => PyErr::from_type_bound(c, msg),
            Err(_) if class == "SimulationError" => PyRuntimeError::new_err(msg),
            Err(_) => PyValueError::new_err(msg),
        }
    })
}

/// Runs `work` without the GIL on a helper thread while this (the calling, normally the
/// main) thread checks Python's signals every 50 ms: Ctrl-C, or a SIGTERM handler that
/// raises, asks the core to stop (`crackle_core::error::request_stop`) and the Python
/// exception is returned once the work has stopped (within one relaxation step).
fn interruptible<T: Send>(py: Python<'_>, work: impl FnOnce() -> T + Send) -> PyResult<T> {
    use std::sync::mpsc;
    use std::time::Duration;
    py.check_signals()?;
    crackle_core::error::clear_stop();
    std::thread::scope(|s| {
        let (tx, rx) = mpsc::channel();
        s.spawn(move || {
            let _ = tx.send(work());
        });
        let rx = std::sync::Mutex::new(rx); // allow_threads needs a Sync receiver
        loop {
            match py.allow_threads(|| rx.lock().unwrap().recv_timeout(Duration::from_millis(50))) {
                Ok(v) => return Ok(v),
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(PyRuntimeError::new_err("the core's worker thread panicked"))
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
            }
            if let Err(e) = py.check_signals() {
                crackle_core::error::request_stop();
                let _ = py.allow_threads(|| rx.lock().unwrap().recv());
                crackle_core::error::clear_stop();
                return Err(e);
            }
        }
    })
}

fn to_py(e: Error) -> PyErr {
    if matches!(e, Error::Interrupted) {
        return pyo3::exceptions::PyKeyboardInterrupt::new_err("interrupted");
    }
    let class = match e {
        Error::Mesh(_) => "MeshError",
        Error::Param(_) => "ParamError",
        Error::Input(_) => "InputError",
        Error::Numeric(_) | Error::Interrupted => "SimulationError",
    };
    crackle_err(class, e.to_string())
}

fn mesh_err(msg: String) -> PyErr {
    crackle_err("MeshError", msg)
}

fn param_err(msg: String) -> PyErr {
    crackle_err("ParamError", msg)
}

fn read_mesh(
    vertices: &PyReadonlyArray2<'_, f64>,
    faces: &Bound<'_, PyAny>,
) -> PyResult<(Vec<[f64; 3]>, Vec<[i64; 3]>)> {
    let v = vertices.as_array();
    if v.ncols() != 3 {
        return Err(mesh_err(format!(
            "vertices must have shape (n, 3), got {:?}",
            v.shape()
        )));
    }
    let np = faces.py().import_bound("numpy")?;
    let f = np.call_method1("asarray", (faces, "int64"))?;
    let f: PyReadonlyArray2<'_, i64> = f
        .extract()
        .map_err(|_| mesh_err("faces must be a 2-D integer array of shape (m, 3)".into()))?;
    let f = f.as_array();
    if f.ncols() != 3 {
        return Err(mesh_err(format!(
            "faces must have shape (m, 3) (triangles only), got {:?}",
            f.shape()
        )));
    }
    let pos = v.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect();
    let tri = f.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect();
    Ok((pos, tri))
}

/// An (n, N) numpy array that takes over `data`'s buffer (no copy: numpy frees it through
/// the Vec), so a result's arrays exist once, not once in Rust and once more in Python.
fn rows<const N: usize, T: Copy + numpy::Element>(py: Python<'_>, data: Vec<[T; N]>) -> PyObject {
    let n = data.len();
    Array2::from_shape_vec((n, N), flatten(data))
        .unwrap()
        .into_pyarray_bound(py)
        .into_any()
        .unbind()
}

/// `Vec<[T; N]>` as the `Vec<T>` of its elements, in place.
fn flatten<const N: usize, T>(data: Vec<[T; N]>) -> Vec<T> {
    assert!(N > 0 && std::mem::size_of::<[T; N]>() == N * std::mem::size_of::<T>());
    let mut data = std::mem::ManuallyDrop::new(data);
    let (ptr, len, cap) = (data.as_mut_ptr(), data.len(), data.capacity());
    // SAFETY: [T; N] is N contiguous T with T's alignment, so the allocation of `cap` arrays
    // is the allocation of `cap * N` elements (same size, same alignment) and its first
    // `len * N` are initialised; `data` is not dropped, so the buffer has one owner.
    unsafe { Vec::from_raw_parts(ptr as *mut T, len * N, cap * N) }
}

/// Every parameter with its symbol, default, equation and doc (Table 8.1 + extras).
#[pyfunction]
fn param_specs(py: Python<'_>) -> PyResult<PyObject> {
    let out = PyList::empty_bound(py);
    for s in params::SPECS {
        let d = PyDict::new_bound(py);
        d.set_item("name", s.name)?;
        d.set_item("symbol", s.symbol)?;
        d.set_item("default", s.default)?;
        d.set_item("kind", if s.integer { "int" } else { "float" })?;
        d.set_item("equation", s.equation)?;
        d.set_item("doc", s.doc)?;
        out.append(d)?;
    }
    Ok(out.into_any().unbind())
}

/// Validates a triangle soup as the core would (raises ValueError naming the problem).
#[pyfunction]
fn check_mesh(
    py: Python<'_>,
    vertices: PyReadonlyArray2<'_, f64>,
    faces: &Bound<'_, PyAny>,
) -> PyResult<PyObject> {
    let (pos, tri) = read_mesh(&vertices, faces)?;
    let (mesh, report) = Mesh::from_triangles(&pos, &tri).map_err(|e| to_py(e.into()))?;
    let d = PyDict::new_bound(py);
    d.set_item("vertices_in", pos.len())?;
    d.set_item("faces_in", tri.len())?;
    d.set_item("merged_vertices", report.merged_vertices)?;
    d.set_item("unreferenced_removed", report.unreferenced_removed)?;
    d.set_item("vertices", mesh.n_vertices())?;
    d.set_item("faces", mesh.n_faces())?;
    d.set_item("boundary_loops", mesh.outline_loops().len())?;
    d.set_item("mean_edge", crackle_core::mesh::mean_edge_length(&mesh))?;
    let mut min_angle = f64::INFINITY;
    for f in 0..mesh.n_faces() as u32 {
        let p = mesh.face_pos(f);
        for k in 0..3 {
            let a = crackle_core::math::sub(&p[(k + 1) % 3], &p[k]);
            let b = crackle_core::math::sub(&p[(k + 2) % 3], &p[k]);
            let c = crackle_core::math::dot(&a, &b)
                / (crackle_core::math::norm(&a) * crackle_core::math::norm(&b));
            min_angle = min_angle.min(c.clamp(-1.0, 1.0).acos().to_degrees());
        }
    }
    d.set_item("min_angle_deg", min_angle)?;
    Ok(d.into_any().unbind())
}

/// Params from a {name: number} dict over the defaults.
fn read_params(params: Option<&Bound<'_, PyDict>>) -> PyResult<Params> {
    let mut p = Params::default();
    if let Some(d) = params {
        override_params(&mut p, d)?;
    }
    Ok(p)
}

/// Sets each {name: number} of `d` on `p`; unknown names and non-numbers are refused.
fn override_params(p: &mut Params, d: &Bound<'_, PyDict>) -> PyResult<()> {
    for (k, v) in d.iter() {
        let name: String = k.extract()?;
        let value: f64 = v
            .extract()
            .map_err(|_| param_err(format!("parameter '{name}' must be a number, got {v}")))?;
        p.set(&name, value).map_err(|e| param_err(e.to_string()))?;
    }
    Ok(())
}

/// A running simulation (see `_core.pyi`).
#[pyclass(module = "crackle._core")]
struct Simulation {
    inner: CoreSim,
}

#[pymethods]
impl Simulation {
    #[new]
    #[pyo3(signature = (vertices, faces, params=None, seed=0, fixed=None, threads=0, sep_scale=None, period=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        vertices: PyReadonlyArray2<'_, f64>,
        faces: &Bound<'_, PyAny>,
        params: Option<&Bound<'_, PyDict>>,
        seed: u64,
        fixed: Option<PyReadonlyArray1<'_, bool>>,
        threads: usize,
        sep_scale: Option<PyReadonlyArray1<'_, f64>>,
        period: Option<(f64, f64)>,
    ) -> PyResult<Self> {
        let (pos, tri) = read_mesh(&vertices, faces)?;
        let periodic = period.map(|(px, py)| [px, py]);
        let p = read_params(params)?;
        let fixed: Option<Vec<bool>> = fixed.map(|f| f.as_array().to_vec());
        let sep_scale: Option<Vec<f64>> = sep_scale.map(|s| s.as_array().to_vec());
        let inputs = Inputs {
            fixed: fixed.as_deref(),
            sep_scale: sep_scale.as_deref(),
        };
        let inner = interruptible(py, || {
            CoreSim::periodic(&pos, &tri, periodic, p, seed, inputs, threads)
        })?
        .map_err(to_py)?;
        Ok(Simulation { inner })
    }

    #[getter]
    fn iteration(&self) -> u32 {
        self.inner.iteration
    }
    #[getter]
    fn done(&self) -> bool {
        self.inner.done
    }
    #[getter]
    fn warnings(&self) -> Vec<String> {
        self.inner.warnings.clone()
    }

    fn step(&mut self, py: Python<'_>) -> PyResult<bool> {
        let inner = &mut self.inner;
        interruptible(py, || inner.step())?.map_err(to_py)
    }

    #[pyo3(signature = (callback=None))]
    fn run(&mut self, py: Python<'_>, callback: Option<PyObject>) -> PyResult<()> {
        loop {
            let inner = &mut self.inner;
            let more = interruptible(py, || inner.step())?.map_err(to_py)?;
            if let Some(cb) = &callback {
                cb.call1(py, (self.inner.iteration, self.inner.params.iterations))?;
            }
            py.check_signals()?;
            if !more {
                return Ok(());
            }
        }
    }

    /// While true the run does not stop early (a heuristic stage is still to come).
    #[getter]
    fn hold_open(&self) -> bool {
        self.inner.hold_open
    }
    #[setter]
    fn set_hold_open(&mut self, value: bool) {
        self.inner.hold_open = value;
    }

    /// Changes parameters between iterations (a dict of overrides of the current ones).
    fn set_params(&mut self, params: &Bound<'_, PyDict>) -> PyResult<()> {
        let mut p = self.inner.params.clone();
        override_params(&mut p, params)?;
        self.inner.set_params(p).map_err(to_py)
    }

    #[getter]
    fn n_faces(&self) -> usize {
        self.inner.mesh.n_faces()
    }
    #[getter]
    fn n_vertices(&self) -> usize {
        self.inner.mesh.n_vertices()
    }

    /// σ_f += Eᵀ T_f E for world-space symmetric tensors T (n_faces, 6): xx xy xz yy yz zz.
    fn add_stress(&mut self, tensors: PyReadonlyArray2<'_, f64>) -> PyResult<()> {
        let a = tensors.as_array();
        if a.ncols() != 6 {
            return Err(crackle_err(
                "InputError",
                format!(
                    "stress tensors must have shape (n_faces, 6), got {:?}",
                    a.shape()
                ),
            ));
        }
        let t: Vec<[f64; 6]> = a
            .rows()
            .into_iter()
            .map(|r| [r[0], r[1], r[2], r[3], r[4], r[5]])
            .collect();
        self.inner.add_world_stress(&t).map_err(to_py)
    }

    /// σ_f *= k_f per current face.
    fn scale_stress(&mut self, factors: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        let k = factors.as_array().to_vec();
        self.inner.scale_stress(&k).map_err(to_py)
    }

    /// Replaces the fixed mask (per current vertex).
    fn set_fixed(&mut self, mask: PyReadonlyArray1<'_, bool>) -> PyResult<()> {
        let m = mask.as_array().to_vec();
        self.inner.set_fixed(&m).map_err(to_py)
    }

    /// Replaces the separation-tensor scale s_n (per current vertex).
    fn set_sep_scale(&mut self, scale: PyReadonlyArray1<'_, f64>) -> PyResult<()> {
        let s = scale.as_array().to_vec();
        self.inner.set_sep_scale(&s).map_err(to_py)
    }

    /// Current face centroids and unit normals (input units): (centroids, normals).
    fn face_frames(&self, py: Python<'_>) -> (PyObject, PyObject) {
        let (c, n) = self.inner.face_frames();
        (rows(py, c), rows(py, n))
    }

    /// Current vertex positions (input units) and their origins.
    fn vertex_positions(&self, py: Python<'_>) -> (PyObject, PyObject) {
        let inv = 1.0 / self.inner.scale;
        let p: Vec<[f64; 3]> = self
            .inner
            .mesh
            .pos
            .iter()
            .map(|p| p.map(|x| x * inv))
            .collect();
        (
            rows(py, p),
            self.inner
                .mesh
                .origin
                .clone()
                .into_pyarray_bound(py)
                .into_any()
                .unbind(),
        )
    }

    /// Finishing (§6.4): continues every crack tip until it ends on a crack or boundary.
    #[pyo3(signature = (max_rounds=1000))]
    fn finish(&mut self, py: Python<'_>, max_rounds: u32) -> PyResult<u32> {
        let inner = &mut self.inner;
        interruptible(py, || inner.finish(max_rounds))?.map_err(to_py)
    }

    /// The joint set now running (§7).
    #[getter]
    fn set(&self) -> u32 {
        self.inner.set
    }

    /// Merges every open crack (§7.3): {"edges": merged, "vertices_joined": removed copies}.
    fn merge_sets(&mut self, py: Python<'_>) -> PyResult<PyObject> {
        let r = self.inner.merge_sets();
        let d = PyDict::new_bound(py);
        d.set_item("edges", r.edges)?;
        d.set_item("vertices_joined", r.vertices_joined)?;
        Ok(d.into_any().unbind())
    }

    /// Starts the next joint set with these parameters (§7.1 step 4).
    #[pyo3(signature = (params=None))]
    fn begin_set(&mut self, params: Option<&Bound<'_, PyDict>>) -> PyResult<()> {
        let p = read_params(params)?;
        self.inner.begin_set(p).map_err(to_py)
    }

    /// Cuts edges (k, 2) of current vertex ids as cracks, with per-edge set bitmask and
    /// iteration: a network carried from a proxy run. Returns the number of edges cut.
    fn carry_cracks(
        &mut self,
        pairs: PyReadonlyArray2<'_, u32>,
        masks: PyReadonlyArray1<'_, u32>,
        iterations: PyReadonlyArray1<'_, u32>,
    ) -> PyResult<usize> {
        let p = pairs.as_array();
        if p.ncols() != 2 || masks.len()? != p.nrows() || iterations.len()? != p.nrows() {
            return Err(crackle_err(
                "InputError",
                "carry_cracks takes (k, 2) pairs and (k,) masks and iterations".into(),
            ));
        }
        let pairs: Vec<[u32; 2]> = p.rows().into_iter().map(|r| [r[0], r[1]]).collect();
        self.inner
            .carry_cracks(&pairs, masks.as_slice()?, iterations.as_slice()?)
            .map_err(to_py)
    }

    /// Re-opens the merged sets' edges and combines displacements (§7.4).
    fn reopen_sets(&mut self, py: Python<'_>) -> PyResult<PyObject> {
        let r = self.inner.reopen_sets();
        let d = PyDict::new_bound(py);
        d.set_item("edges", r.edges)?;
        d.set_item("shared", r.shared)?;
        d.set_item("copies", r.copies)?;
        d.set_item("corner_spread", r.corner_spread)?;
        Ok(d.into_any().unbind())
    }

    fn validate(&self) -> PyResult<()> {
        self.inner
            .mesh
            .validate()
            .map_err(|e| crackle_err("SimulationError", e))
    }

    fn result(&self, py: Python<'_>) -> PyResult<PyObject> {
        let r = self.inner.result();
        let d = PyDict::new_bound(py);
        d.set_item("vertices", rows(py, r.vertices))?;
        d.set_item("faces", rows(py, r.faces))?;
        d.set_item("origin", r.origin.into_pyarray_bound(py))?;
        d.set_item("face_stress", rows(py, r.face_stress))?;
        d.set_item("crack_sides", rows(py, r.crack_sides))?;
        d.set_item("nodes", rows(py, r.nodes))?;
        d.set_item("normals", rows(py, r.normals))?;
        d.set_item("side_sets", r.side_sets.into_pyarray_bound(py))?;
        d.set_item("edges", rows(py, r.edges))?;
        d.set_item("edge_sets", r.edge_sets.into_pyarray_bound(py))?;
        d.set_item("tips", r.tips.into_pyarray_bound(py))?;
        let outline = PyList::empty_bound(py);
        for lp in r.outline {
            outline.append(lp.into_pyarray_bound(py))?;
        }
        d.set_item("outline", outline)?;
        match r.period {
            Some(p) => {
                d.set_item("period", (p[0], p[1]))?;
                d.set_item("edge_offsets", rows(py, r.edge_offsets))?;
            }
            None => d.set_item("period", py.None())?,
        }
        d.set_item("displacement", rows(py, r.displacement))?;
        d.set_item("area", r.area)?;
        d.set_item("scale", r.scale)?;
        let counts = PyDict::new_bound(py);
        for (k, v) in &r.counts {
            counts.set_item(*k, *v)?;
        }
        d.set_item("counts", counts)?;
        let secs = PyDict::new_bound(py);
        for (k, v) in &r.seconds {
            secs.set_item(*k, *v)?;
        }
        d.set_item("seconds", secs)?;
        d.set_item("stability_dt", r.stability_dt / r.scale.powi(0))?;
        d.set_item("relax_dt", r.relax_dt)?;
        Ok(d.into_any().unbind())
    }
}

/// STREAM-like triad bandwidth in GB/s (arrays of n doubles, best of reps).
#[pyfunction]
#[pyo3(signature = (n=1 << 24, reps=5, threads=0))]
fn triad_bandwidth(py: Python<'_>, n: usize, reps: usize, threads: usize) -> f64 {
    py.allow_threads(|| crackle_core::bench::triad_bandwidth(n, reps, threads))
}

/// Edge paths along mesh edges that follow straight segments between vertex pairs
/// (crackle_core::trace): one uint32 array of vertex ids per segment (empty if unreachable).
#[pyfunction]
#[pyo3(signature = (vertices, faces, segments, guide_points=None, guide_offsets=None))]
fn trace_segments(
    py: Python<'_>,
    vertices: PyReadonlyArray2<'_, f64>,
    faces: PyReadonlyArray2<'_, u32>,
    segments: PyReadonlyArray2<'_, u32>,
    guide_points: Option<PyReadonlyArray2<'_, f64>>,
    guide_offsets: Option<PyReadonlyArray1<'_, i64>>,
) -> PyResult<Vec<PyObject>> {
    let v = vertices.as_array();
    let f = faces.as_array();
    let s = segments.as_array();
    let n = v.nrows() as u32;
    if v.ncols() != 3 || f.ncols() != 3 || s.ncols() != 2 {
        return Err(crackle_err(
            "InputError",
            "trace_segments takes (n, 3) vertices, (m, 3) faces, (k, 2) segments".into(),
        ));
    }
    if f.iter().chain(s.iter()).any(|&i| i >= n) {
        return Err(crackle_err(
            "InputError",
            "trace_segments: a vertex index is out of range".into(),
        ));
    }
    let pos: Vec<[f64; 3]> = v.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect();
    let tris: Vec<[u32; 3]> = f.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect();
    let segs: Vec<[u32; 2]> = s.rows().into_iter().map(|r| [r[0], r[1]]).collect();
    let mut guides: Vec<Vec<[f64; 3]>> = Vec::new();
    if let (Some(gp), Some(go)) = (guide_points, guide_offsets) {
        let gp = gp.as_array();
        let go = go.as_slice()?;
        if gp.ncols() != 3
            || go.len() != segs.len() + 1
            || go.windows(2).any(|w| w[0] > w[1])
            || go.last().map_or(false, |&e| e as usize > gp.nrows())
            || go[0] < 0
        {
            return Err(crackle_err(
                "InputError",
                "trace_segments: guides need (P, 3) points and k + 1 increasing offsets".into(),
            ));
        }
        guides = go
            .windows(2)
            .map(|w| {
                (w[0] as usize..w[1] as usize)
                    .map(|i| [gp[[i, 0]], gp[[i, 1]], gp[[i, 2]]])
                    .collect()
            })
            .collect();
    }
    let paths =
        py.allow_threads(|| crackle_core::mesh::trace::trace_segments(&pos, &tris, &segs, &guides));
    Ok(paths
        .into_iter()
        .map(|p| p.into_pyarray_bound(py).into_any().unbind())
        .collect())
}

/// Distance from each point to the nearest segment a[i]-b[i], at most cap (exact;
/// crackle_core::mesh::nearest): the crack distance of the outputs.
#[pyfunction]
fn segment_distances<'py>(
    py: Python<'py>,
    points: PyReadonlyArray2<'_, f64>,
    a: PyReadonlyArray2<'_, f64>,
    b: PyReadonlyArray2<'_, f64>,
    cap: f64,
) -> PyResult<PyObject> {
    let rows3 = |x: &PyReadonlyArray2<'_, f64>| -> PyResult<Vec<[f64; 3]>> {
        let x = x.as_array();
        if x.ncols() != 3 {
            return Err(crackle_err(
                "InputError",
                "segment_distances takes (n, 3) arrays".into(),
            ));
        }
        Ok(x.rows().into_iter().map(|r| [r[0], r[1], r[2]]).collect())
    };
    let (p, a, b) = (rows3(&points)?, rows3(&a)?, rows3(&b)?);
    if a.len() != b.len() {
        return Err(crackle_err(
            "InputError",
            "segment_distances: a and b differ in length".into(),
        ));
    }
    let d = py.allow_threads(|| crackle_core::mesh::nearest::segment_distances(&p, &a, &b, cap));
    Ok(d.into_pyarray_bound(py).into_any().unbind())
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add_function(wrap_pyfunction!(param_specs, m)?)?;
    m.add_function(wrap_pyfunction!(check_mesh, m)?)?;
    m.add_function(wrap_pyfunction!(triad_bandwidth, m)?)?;
    m.add_function(wrap_pyfunction!(trace_segments, m)?)?;
    m.add_function(wrap_pyfunction!(segment_distances, m)?)?;
    // Constants Python needs; the package reads them here instead of copying them.
    m.add("MEAN_EDGE", crackle_core::sim::SIM_MEAN_EDGE)?;
    m.add("MAX_SETS", crackle_core::sim::MAX_SETS)?;
    m.add(
        "RELAX_BYTES_PER_TRI_STEP",
        crackle_core::bench::RELAX_BYTES_PER_TRI_STEP,
    )?;
    m.add_class::<Simulation>()?;
    Ok(())
}
