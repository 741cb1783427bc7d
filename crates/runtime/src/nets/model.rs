//! The tract loading chain for one contract model, as visible stages:
//! bytes → ONNX proto → contract (metadata) → graph check (declared tensors) → tract model
//! with fixed input facts → optimised → runnable plan → one reused state.
//!
//! Inputs live in preallocated tensors written in place; a tick hands tract reference-counted
//! handles to them (no copy), so the only allocations per run are tract's own.

use super::contract::{shape_text, Contract, Dim, Role, TensorSpec};
use super::error::NetError;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tract_onnx::pb;
use tract_onnx::prelude::*;

/// ONNX `TensorProto.DataType` code for f32.
const ONNX_FLOAT: i32 = 1;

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
        let bytes = std::fs::read(path).map_err(|cause| NetError::Read {
            path: path.to_owned(),
            role: role.name(),
            cause,
        })?;
        Model::from_bytes(&bytes, path, role, batch)
    }

    /// Loads model bytes as `role`; `path` names the model in messages.
    pub fn from_bytes(
        bytes: &[u8],
        path: &Path,
        role: Role,
        batch: usize,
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
        let proto = onnx()
            .proto_model_for_read(&mut &bytes[..])
            .map_err(|e| NetError::Decode {
                path: path.to_owned(),
                role: role_name,
                len: bytes.len(),
                message: format!("{e:#}"),
            })?;
        let props: Vec<(String, String)> = proto
            .metadata_props
            .iter()
            .map(|p| (p.key.clone(), p.value.clone()))
            .collect();
        let contract = Contract::from_metadata(path, role, &props)?;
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

        let mut model = onnx()
            .model_for_proto_model(&proto)
            .map_err(tract_err("parse the graph"))?;
        for (i, spec) in input_specs.iter().enumerate() {
            let fact = InferenceFact::dt_shape(f32::datum_type(), spec.concrete(batch));
            model
                .set_input_fact(i, fact)
                .map_err(tract_err("fix the input facts"))?;
        }
        let typed = model
            .into_optimized()
            .map_err(tract_err("type and optimise the graph"))?;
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
        // tract drops its handles at the end of each run, so the tensor is ours again here.
        let Some(tensor) = Arc::get_mut(slot) else {
            return Err(run_err(format!(
                "input #{index} is still shared with tract"
            )));
        };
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
        let outputs = self.state.run(inputs).map_err(|e| NetError::Run {
            path: self.path.clone(),
            role: self.contract.role.name(),
            message: format!("{e:#}"),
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
