//! The tract loading chain for one contract model, as visible stages:
//! bytes → ONNX proto → contract (metadata) → graph check (declared tensors) → tract model
//! with fixed input facts → optimised → runnable plan → one reused state.
//!
//! Inputs live in preallocated tensors written in place; a tick hands tract reference-counted
//! handles to them (no copy), so the only allocations per run are tract's own.

use super::contract::{shape_text, Contract, Dim, Role, TensorSpec};
use super::error::NetError;
use crate::input::{self, InputError};
use std::cell::{Cell, RefCell};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Once};
use tract_onnx::pb;
use tract_onnx::prelude::*;

/// ONNX `TensorProto.DataType` code for f32.
const ONNX_FLOAT: i32 = 1;
/// ONNX IR versions whose protos this runtime reads (IR 3 brought `opset_import`; IR 11 is
/// ONNX 1.18's). The shipped models are IR 8.
const IR_VERSIONS: std::ops::RangeInclusive<i64> = 3..=11;
/// Default-domain operator sets tract is tested against (tract warns, and may misread, outside
/// them). The shipped models are opset 17.
const OPSETS: std::ops::RangeInclusive<i64> = 9..=18;
/// Most f32 values of all inputs together at the load's batch size (1 GiB): what is
/// preallocated at load, bounded before it is.
const MAX_INPUT_VALUES: u64 = 1 << 28;
/// Most elements of any one tensor the typed graph computes: a shape from the file (a Reshape,
/// an Expand, a ConstantOfShape) must not size an allocation the robot cannot make (1 GiB of
/// f32).
const MAX_TENSOR_VALUES: u64 = 1 << 28;

/// Reads a model file through the size-bounded reader: a FIFO, a device or a directory is
/// refused, not read.
pub(crate) fn read_model(path: &Path, role: Role) -> Result<Vec<u8>, NetError> {
    input::read_bounded(path, input::MODEL_LIMIT, "a model").map_err(|e| match e {
        InputError::Io { path, cause } => NetError::Read {
            path,
            role: role.name(),
            cause,
        },
        other => NetError::Input {
            role: role.name(),
            cause: other,
        },
    })
}

thread_local! {
    /// Set while [`guarded`] runs: a panic then is reported as an error, not printed.
    static QUIET: Cell<bool> = const { Cell::new(false) };
    /// Where the last quiet panic happened, for the error message.
    static LAST_PANIC: RefCell<Option<String>> = const { RefCell::new(None) };
}

/// Clears the upper halves of the vector registers before each of tract's ops and after a run.
///
/// tract's x86-64 matrix kernels are AVX and AVX-512 assembly that return with those halves
/// in use. Code built for baseline x86-64 is SSE, and each SSE instruction then waits on the
/// upper state: tract's own code between its kernels and our frame preprocessing ran several
/// times slower after a run (the preprocess 28 µs instead of 5 on an AMD EPYC). Builds with AVX
/// enabled (`-C target-cpu=native`, the robot build) emit VEX code, which does not wait, and
/// clear the state themselves, so there this compiles to nothing.
#[inline]
fn clear_upper_vector_state() {
    #[cfg(all(target_arch = "x86_64", not(target_feature = "avx")))]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX (checked above), and code compiled without AVX keeps no
        // value in the upper halves that `vzeroupper` clears; the low 128 bits stay.
        unsafe { std::arch::asm!("vzeroupper", options(nomem, nostack, preserves_flags)) }
    }
}

/// Runs `f`, turning a panic inside it (tract on a hostile graph, an image decoder on hostile
/// bytes) into an error message. The process's panic hook still prints panics outside a
/// guarded call.
pub(crate) fn guarded<T>(f: impl FnOnce() -> T) -> Result<T, String> {
    static HOOK: Once = Once::new();
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if QUIET.with(Cell::get) {
                let at = info
                    .location()
                    .map(|l| format!(" at {}:{}", l.file(), l.line()))
                    .unwrap_or_default();
                LAST_PANIC.with(|p| *p.borrow_mut() = Some(at));
            } else {
                previous(info);
            }
        }));
    });
    let was = QUIET.with(|q| q.replace(true));
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    QUIET.with(|q| q.set(was));
    result.map_err(|payload| {
        let message = payload
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| payload.downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "(no message)".into());
        let at = LAST_PANIC
            .with(|p| p.borrow_mut().take())
            .unwrap_or_default();
        format!("internal error in a dependency{at}: {message}")
    })
}

/// A checked, optimised, runnable contract model at a fixed batch size.
pub struct Model {
    path: PathBuf,
    contract: Contract,
    batch: usize,
    input_specs: Vec<TensorSpec>,
    output_specs: Vec<TensorSpec>,
    /// Concrete output shapes, precomputed so the per-run check allocates nothing.
    output_shapes: Vec<Vec<usize>>,
    inputs: Vec<Arc<Tensor>>,
    /// The plan's input node ids, whose values tract may keep between runs.
    input_nodes: Vec<usize>,
    state: TypedSimpleState,
    outputs: TVec<TValue>,
}

impl std::fmt::Debug for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Model")
            .field("path", &self.path)
            .field("role", &self.contract.role)
            .field("batch", &self.batch)
            .finish_non_exhaustive()
    }
}

impl Model {
    /// Reads `path` and loads it as `role` at batch size `batch`.
    pub fn load(path: &Path, role: Role, batch: usize) -> Result<Model, NetError> {
        let bytes = read_model(path, role)?;
        Model::from_bytes(&bytes, path, role, batch)
    }

    /// Loads model bytes as `role`; `path` names the model in messages. Any bytes are
    /// refused with an error, never a panic (tract's panics are caught here).
    pub fn from_bytes(
        bytes: &[u8],
        path: &Path,
        role: Role,
        batch: usize,
    ) -> Result<Model, NetError> {
        Model::from_bytes_checked(bytes, path, role, batch, |_| Ok(()))
    }

    /// As [`Model::from_bytes`], with `check` run on the contract before any tensor is made
    /// (a caller's own limits, such as the widest hidden state it can hold).
    pub fn from_bytes_checked(
        bytes: &[u8],
        path: &Path,
        role: Role,
        batch: usize,
        check: impl FnOnce(&Contract) -> Result<(), NetError>,
    ) -> Result<Model, NetError> {
        let tract_panic = |stage: &'static str| {
            move |message: String| NetError::Tract {
                path: path.to_owned(),
                role: role.name(),
                stage,
                message,
            }
        };
        guarded(|| Model::build(bytes, path, role, batch, check))
            .map_err(tract_panic("load the model"))?
    }

    fn build(
        bytes: &[u8],
        path: &Path,
        role: Role,
        batch: usize,
        check: impl FnOnce(&Contract) -> Result<(), NetError>,
    ) -> Result<Model, NetError> {
        let role_name = role.name();
        let tract_err = |stage: &'static str| {
            move |e: TractError| NetError::Tract {
                path: path.to_owned(),
                role: role_name,
                stage,
                message: format!("{e:#}"),
            }
        };
        let batch = batch.max(1);
        if bytes.is_empty() {
            return Err(NetError::Empty {
                path: path.to_owned(),
                role: role_name,
            });
        }
        let proto = onnx()
            .proto_model_for_read(&mut &bytes[..])
            .map_err(|e| NetError::Decode {
                path: path.to_owned(),
                role: role_name,
                len: bytes.len(),
                message: format!("{e:#}"),
            })?;
        check_header(&proto, bytes.len(), path, role_name)?;
        let props: Vec<(String, String)> = proto
            .metadata_props
            .iter()
            .map(|p| (p.key.clone(), p.value.clone()))
            .collect();
        let contract = Contract::from_metadata(path, role, &props)?;
        check(&contract)?;
        let graph = proto.graph.as_ref().ok_or_else(|| NetError::Graph {
            path: path.to_owned(),
            role: role_name,
            what: "graph".into(),
            expected: "a graph".into(),
            found: "none".into(),
        })?;
        let input_specs = contract.inputs();
        let output_specs = contract.outputs();
        let initializers: Vec<&str> = graph.initializer.iter().map(|t| t.name.as_str()).collect();
        let declared_inputs: Vec<&pb::ValueInfoProto> = graph
            .input
            .iter()
            .filter(|v| !initializers.contains(&v.name.as_str()))
            .collect();
        let declared_outputs: Vec<&pb::ValueInfoProto> = graph.output.iter().collect();
        check_declared(path, role_name, "input", &input_specs, &declared_inputs)?;
        check_declared(path, role_name, "output", &output_specs, &declared_outputs)?;

        // Checked before tract makes anything of the graph.
        let input_values = input_specs.iter().fold(0u64, |sum, spec| {
            let n = spec
                .concrete(batch)
                .iter()
                .fold(1u64, |n, &d| n.saturating_mul(d as u64));
            sum.saturating_add(n)
        });
        if input_values > MAX_INPUT_VALUES {
            return Err(NetError::TooLarge {
                path: path.to_owned(),
                role: role_name,
                what: format!("the number of input values at batch {batch}"),
                found: input_values,
                max: MAX_INPUT_VALUES,
            });
        }
        let mut model = onnx()
            .model_for_proto_model(&proto)
            .map_err(tract_err("parse the graph"))?;
        for (i, spec) in input_specs.iter().enumerate() {
            let fact = InferenceFact::dt_shape(f32::datum_type(), spec.concrete(batch));
            model
                .set_input_fact(i, fact)
                .map_err(tract_err("fix the input facts"))?;
        }
        let typed = model.into_typed().map_err(tract_err("type the graph"))?;
        check_computed_sizes(&typed, path, role_name)?;
        let typed = typed
            .into_optimized()
            .map_err(tract_err("optimise the graph"))?;
        let output_shapes: Vec<Vec<usize>> =
            output_specs.iter().map(|s| s.concrete(batch)).collect();
        for (i, (spec, expected)) in output_specs.iter().zip(&output_shapes).enumerate() {
            let fact = typed
                .output_fact(i)
                .map_err(tract_err("read the output facts"))?;
            let found = fact.shape.as_concrete().map(|s| s.to_vec());
            if fact.datum_type != f32::datum_type() || found.as_ref() != Some(expected) {
                return Err(NetError::Graph {
                    path: path.to_owned(),
                    role: role_name,
                    what: format!("computed output `{}` at batch {batch}", spec.name),
                    expected: format!("f32 {expected:?}"),
                    found: format!("{:?} {:?}", fact.datum_type, fact.shape),
                });
            }
        }
        let plan = typed
            .into_runnable()
            .map_err(tract_err("make a runnable plan"))?;
        let input_nodes: Vec<usize> = plan
            .model()
            .input_outlets()
            .map_err(tract_err("read the input nodes"))?
            .iter()
            .map(|o| o.node)
            .collect();
        let state = TypedSimpleState::new(&plan).map_err(tract_err("spawn a state"))?;
        let mut inputs = Vec::with_capacity(input_specs.len());
        for spec in &input_specs {
            let t = Tensor::zero::<f32>(&spec.concrete(batch))
                .map_err(tract_err("allocate an input tensor"))?;
            inputs.push(Arc::new(t));
        }
        Ok(Model {
            path: path.to_owned(),
            contract,
            batch,
            input_specs,
            output_specs,
            output_shapes,
            inputs,
            input_nodes,
            state,
            outputs: TVec::new(),
        })
    }

    pub fn contract(&self) -> &Contract {
        &self.contract
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The batch size fixed at load.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// The preallocated values of input `index` (contract order), to write in place.
    pub fn input_mut(&mut self, index: usize) -> Result<&mut [f32], NetError> {
        let run_err = |message: String| NetError::Run {
            path: self.path.clone(),
            role: self.contract.role.name(),
            message,
        };
        let Some(slot) = self.inputs.get_mut(index) else {
            return Err(run_err(format!("no input #{index}")));
        };
        // tract drops its handles at the end of each run, so the tensor is ours again here;
        // an output that is an input passed through (h_next = h) still holds one, and the
        // tensor is then copied before it is written (only such a model allocates here).
        let tensor = Arc::make_mut(slot);
        let view = tensor
            .to_plain_array_view_mut::<f32>()
            .map_err(|e| run_err(format!("input #{index}: {e:#}")))?;
        view.into_slice()
            .ok_or_else(|| run_err(format!("input #{index} is not contiguous")))
    }

    /// Copies `values` into input `index`, checking the length.
    pub fn set_input(&mut self, index: usize, values: &[f32]) -> Result<(), NetError> {
        let (path, role) = (self.path.clone(), self.contract.role.name());
        let name = self.input_specs.get(index).map(|s| s.name).unwrap_or("?");
        let dst = self.input_mut(index)?;
        if dst.len() != values.len() {
            return Err(NetError::InputLength {
                path,
                role,
                input: name,
                expected: dst.len(),
                found: values.len(),
            });
        }
        dst.copy_from_slice(values);
        Ok(())
    }

    /// Runs the plan on the current inputs and checks every output's shape and finiteness.
    pub fn run(&mut self) -> Result<(), NetError> {
        self.outputs.clear();
        let inputs: TVec<TValue> = self
            .inputs
            .iter()
            .map(|t| TValue::from_const(Arc::clone(t)))
            .collect();
        let state = &mut self.state;
        let outputs = guarded(|| {
            let outputs = state.run_plan_with_eval(inputs, |ctx, op_state, node, values| {
                clear_upper_vector_state();
                tract_onnx::tract_core::plan::eval(ctx, op_state, node, values)
            });
            clear_upper_vector_state();
            outputs.map_err(|e| format!("{e:#}"))
        })
        .and_then(|r| r);
        // tract keeps the value of an input no output needs until the next run (and the
        // whole turn after a failed run): dropped now, so the input tensors are ours again.
        for &node in &self.input_nodes {
            if let Some(value) = self.state.turn_state.values.get_mut(node) {
                *value = None;
            }
        }
        if outputs.is_err() {
            let _ = self.state.reset_turn();
        }
        let outputs = outputs.map_err(|message| NetError::Run {
            path: self.path.clone(),
            role: self.contract.role.name(),
            message,
        })?;
        if outputs.len() != self.output_specs.len() {
            return Err(NetError::Run {
                path: self.path.clone(),
                role: self.contract.role.name(),
                message: format!(
                    "{} outputs, expected {}",
                    outputs.len(),
                    self.output_specs.len()
                ),
            });
        }
        for (i, out) in outputs.iter().enumerate() {
            let spec = &self.output_specs[i];
            if out.shape() != self.output_shapes[i].as_slice() {
                return Err(NetError::Run {
                    path: self.path.clone(),
                    role: self.contract.role.name(),
                    message: format!(
                        "output `{}` has shape {:?}, expected {:?}",
                        spec.name,
                        out.shape(),
                        self.output_shapes[i]
                    ),
                });
            }
            let values = values_of(out).map_err(|message| NetError::Run {
                path: self.path.clone(),
                role: self.contract.role.name(),
                message: format!("output `{}`: {message}", spec.name),
            })?;
            if let Some((index, &value)) = values.iter().enumerate().find(|(_, v)| !v.is_finite()) {
                return Err(NetError::NonFinite {
                    path: self.path.clone(),
                    role: self.contract.role.name(),
                    output: spec.name,
                    index,
                    value,
                });
            }
        }
        self.outputs = outputs;
        Ok(())
    }

    /// Values of output `index` from the last successful run (empty before the first).
    pub fn output(&self, index: usize) -> &[f32] {
        self.outputs
            .get(index)
            .and_then(|t| values_of(t).ok())
            .unwrap_or(&[])
    }
}

fn values_of(t: &TValue) -> Result<&[f32], String> {
    let view = t.try_as_plain_ram().map_err(|e| format!("{e:#}"))?;
    view.as_slice::<f32>().map_err(|e| format!("{e:#}"))
}

/// Checks what the proto says about itself before tract reads the graph: an ONNX IR version
/// and operator set tract handles, no data outside the file, and no tensor claiming more
/// elements than the file could hold.
fn check_header(
    proto: &pb::ModelProto,
    len: usize,
    path: &Path,
    role: &'static str,
) -> Result<(), NetError> {
    let unsupported = |field: &'static str, message: String| NetError::Unsupported {
        path: path.to_owned(),
        role,
        field,
        message,
    };
    if proto.ir_version == 0 && proto.graph.is_none() {
        return Err(NetError::Decode {
            path: path.to_owned(),
            role,
            len,
            message: "no IR version and no graph: not an ONNX model".into(),
        });
    }
    if !IR_VERSIONS.contains(&proto.ir_version) {
        return Err(unsupported(
            "ir_version",
            format!(
                "{} is not one this runtime reads ({}..={})",
                proto.ir_version,
                IR_VERSIONS.start(),
                IR_VERSIONS.end()
            ),
        ));
    }
    let default: Vec<i64> = proto
        .opset_import
        .iter()
        .filter(|o| o.domain.is_empty() || o.domain == "ai.onnx")
        .map(|o| o.version)
        .collect();
    match default.as_slice() {
        [v] if OPSETS.contains(v) => {}
        [v] => {
            return Err(unsupported(
                "opset_import",
                format!(
                    "operator set {v}; tract runs {}..={}",
                    OPSETS.start(),
                    OPSETS.end()
                ),
            ))
        }
        [] => {
            return Err(unsupported(
                "opset_import",
                "no default-domain operator set".into(),
            ))
        }
        more => {
            return Err(unsupported(
                "opset_import",
                format!("{} default-domain operator sets {more:?}", more.len()),
            ))
        }
    }
    if let Some(graph) = &proto.graph {
        // Each element takes at least half a byte (int4) of the file: more cannot be in it.
        let max_elements = (len as u64).saturating_mul(2);
        check_graph_tensors(graph, max_elements, &|message| {
            unsupported("tensor data", message)
        })?;
    }
    Ok(())
}

/// Every tensor in `graph` and its subgraphs is in the file and no larger than it could be.
fn check_graph_tensors(
    graph: &pb::GraphProto,
    max_elements: u64,
    refuse: &dyn Fn(String) -> NetError,
) -> Result<(), NetError> {
    if let Some(t) = graph.sparse_initializer.first() {
        let name = t.values.as_ref().map_or("?", |v| v.name.as_str());
        return Err(refuse(format!(
            "sparse initializer `{name}`: sparse tensors are not supported"
        )));
    }
    for t in &graph.initializer {
        check_tensor(t, max_elements, refuse)?;
    }
    for node in &graph.node {
        for a in &node.attribute {
            for t in a.t.iter().chain(&a.tensors) {
                check_tensor(t, max_elements, refuse)?;
            }
            if a.sparse_tensor.is_some() || !a.sparse_tensors.is_empty() {
                return Err(refuse(format!(
                    "node `{}` attribute `{}`: sparse tensors are not supported",
                    node.name, a.name
                )));
            }
            for g in a.g.iter().chain(&a.graphs) {
                check_graph_tensors(g, max_elements, refuse)?;
            }
        }
    }
    Ok(())
}

/// ONNX `TensorProto.DataLocation.EXTERNAL`.
const DATA_EXTERNAL: i32 = 1;

fn check_tensor(
    t: &pb::TensorProto,
    max_elements: u64,
    refuse: &dyn Fn(String) -> NetError,
) -> Result<(), NetError> {
    if t.data_location == Some(DATA_EXTERNAL) || !t.external_data.is_empty() {
        let location = t
            .external_data
            .iter()
            .find(|e| e.key == "location")
            .map_or("?", |e| e.value.as_str());
        return Err(refuse(format!(
            "tensor `{}` keeps its data outside the model file (external data, location `{location}`); \
             models must be one self-contained file",
            t.name
        )));
    }
    let mut elements = 1u64;
    for &d in &t.dims {
        if d < 0 {
            return Err(refuse(format!(
                "tensor `{}` has a negative dimension {d}",
                t.name
            )));
        }
        elements = elements.saturating_mul(d as u64);
    }
    if elements > max_elements {
        return Err(refuse(format!(
            "tensor `{}` claims dims {:?} ({elements} elements), more than the file holds",
            t.name, t.dims
        )));
    }
    Ok(())
}

/// Every concrete tensor shape the typed graph computes is within [`MAX_TENSOR_VALUES`].
fn check_computed_sizes(
    model: &TypedModel,
    path: &Path,
    role: &'static str,
) -> Result<(), NetError> {
    for node in &model.nodes {
        for (slot, output) in node.outputs.iter().enumerate() {
            let Some(shape) = output.fact.shape.as_concrete() else {
                continue;
            };
            let n = shape.iter().fold(1u64, |n, &d| n.saturating_mul(d as u64));
            if n > MAX_TENSOR_VALUES {
                return Err(NetError::TooLarge {
                    path: path.to_owned(),
                    role,
                    what: format!("output #{slot} of node `{}` ({shape:?})", node.name),
                    found: n,
                    max: MAX_TENSOR_VALUES,
                });
            }
        }
    }
    Ok(())
}

/// Checks the graph's declared inputs or outputs (names, order, f32, shapes) against the contract.
fn check_declared(
    path: &Path,
    role: &'static str,
    kind: &str,
    specs: &[TensorSpec],
    declared: &[&pb::ValueInfoProto],
) -> Result<(), NetError> {
    let graph_err = |what: String, expected: String, found: String| NetError::Graph {
        path: path.to_owned(),
        role,
        what,
        expected,
        found,
    };
    let expected_names: Vec<&str> = specs.iter().map(|s| s.name).collect();
    let found_names: Vec<&str> = declared.iter().map(|v| v.name.as_str()).collect();
    if expected_names != found_names {
        return Err(graph_err(
            format!("{kind} tensors"),
            format!("{expected_names:?}"),
            format!("{found_names:?}"),
        ));
    }
    for (spec, value) in specs.iter().zip(declared) {
        let what = format!("{kind} `{}`", spec.name);
        let expected = format!("f32 {}", shape_text(&spec.shape));
        let tensor = match value.r#type.as_ref().and_then(|t| t.value.as_ref()) {
            Some(pb::type_proto::Value::TensorType(t)) => t,
            None => return Err(graph_err(what, expected, "no tensor type".into())),
        };
        if tensor.elem_type != ONNX_FLOAT {
            return Err(graph_err(
                what,
                expected,
                format!("element type code {}", tensor.elem_type),
            ));
        }
        let Some(shape) = tensor.shape.as_ref() else {
            // No declared shape: the typed facts at load time are checked instead.
            continue;
        };
        let found = declared_shape_text(shape);
        let ok = shape.dim.len() == spec.shape.len()
            && shape.dim.iter().zip(&spec.shape).all(|(d, s)| {
                use pb::tensor_shape_proto::dimension::Value;
                match (&d.value, s) {
                    (Some(Value::DimValue(v)), Dim::Fixed(n)) => *v == *n as i64,
                    // The batch axis may be symbolic, unknown, or fixed in the file.
                    (Some(Value::DimParam(_)) | None, Dim::Batch) => true,
                    (Some(Value::DimValue(v)), Dim::Batch) => *v >= 1,
                    _ => false,
                }
            });
        if !ok {
            return Err(graph_err(what, expected, format!("f32 {found}")));
        }
    }
    Ok(())
}

fn declared_shape_text(shape: &pb::TensorShapeProto) -> String {
    use pb::tensor_shape_proto::dimension::Value;
    let parts: Vec<String> = shape
        .dim
        .iter()
        .map(|d| match &d.value {
            Some(Value::DimValue(v)) => v.to_string(),
            Some(Value::DimParam(p)) => p.clone(),
            None => "?".into(),
        })
        .collect();
    format!("[{}]", parts.join(","))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_panic_inside_a_guarded_call_is_an_error_naming_it() {
        let e = guarded(|| -> u8 { panic!("boom in a hostile graph") }).unwrap_err();
        assert!(
            e.contains("boom in a hostile graph") && e.contains("model.rs"),
            "{e}"
        );
        assert!(!e.contains("panicked"), "{e}");
        assert_eq!(guarded(|| 3).unwrap(), 3);
    }

    #[test]
    fn an_empty_file_is_said_to_be_empty() {
        let e = Model::from_bytes(&[], Path::new("x.onnx"), Role::Inverse, 1).unwrap_err();
        assert!(matches!(e, NetError::Empty { .. }), "{e}");
        assert!(e.to_string().contains("x.onnx") && e.to_string().contains("empty"));
    }
}
