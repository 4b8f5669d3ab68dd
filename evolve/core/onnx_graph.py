"""An MLP policy file as an ONNX model (`evolve export NAME --out FILE.onnx`, the `[onnx]` extra).

The model reads the policy file's arrays and metadata (`evolve.runtime.policyfile`) and does what
`load_policy` does, in ONNX operators: the observation filter (`Sub`, `Div`, `Clip`), one `MatMul`
and `Add` per layer with the activation between layers, and the head (`GreaterOrEqual`, `ArgMax`,
`Tanh` scaled to the bounds, or `Max`/`Min` clipping). Input `obs`: a batch `(n, obs_dim)` of the
file's observation dtype; output `action`: `n` int64 actions, or `(n, k)` float32 ones. Its
actions agree with the policy file's to float32 rounding (ONNX runtimes order their sums as they
like), not bit for bit. NEAT networks are graphs of their own, and float64 MLPs
(`policy.precision`) another dtype: they export to `.npz` only.
"""

import json
from typing import Any

import numpy as np

from evolve.errors import UsageError

OPSET = 17
_ACTIVATIONS = {"tanh": "Tanh", "relu": "Relu", "elu": "Elu"}


class _Graph:
    """ONNX nodes and constants, built in order; each node's output named after it."""

    def __init__(self) -> None:
        from onnx import numpy_helper

        self.nodes: list[Any] = []
        self.constants: list[Any] = []
        self._from_array = numpy_helper.from_array

    def constant(self, name: str, value: Any) -> str:
        self.constants.append(self._from_array(np.asarray(value), name))
        return name

    def node(self, op: str, inputs: list[str], **attributes: Any) -> str:
        from onnx import helper

        out = f"{op.lower()}_{len(self.nodes)}"
        self.nodes.append(helper.make_node(op, inputs, [out], **attributes))
        return out


def _seen(g: _Graph, arrays: dict[str, np.ndarray], meta: dict[str, Any]) -> str:
    """What the network sees of `obs`: filtered (in the filter's dtype), then float32."""
    from onnx import TensorProto, helper

    h = "obs"
    if meta["filter"] is not None:
        mean, std = arrays["obs_mean"], arrays["obs_std"]
        h = g.node("Cast", [h], to=helper.np_dtype_to_tensor_dtype(mean.dtype))
        h = g.node("Sub", [h, g.constant("obs_mean", mean)])
        h = g.node("Div", [h, g.constant("obs_std", std)])
        clip = meta["filter"]["clip"]
        if clip > 0:
            bounds = [g.constant(n, mean.dtype.type(v)) for n, v in (("lo", -clip), ("hi", clip))]
            h = g.node("Clip", [h, *bounds])
    return g.node("Cast", [h], to=TensorProto.FLOAT)


def _action(g: _Graph, z: str, arrays: dict[str, np.ndarray], head: dict[str, Any]) -> str:
    """The head's greedy actions of the network's outputs `z`."""
    from onnx import TensorProto

    if head["kind"] == "binary":
        first = g.node("Gather", [z, g.constant("first", np.int64(0))], axis=1)
        threshold = g.constant("threshold", np.float32(head["threshold"]))
        reached = g.node(
            "Cast", [g.node("GreaterOrEqual", [first, threshold])], to=TensorProto.INT64
        )
        return g.node("Sub", [g.constant("second", np.int64(head["start"] + 1)), reached])
    if head["kind"] == "categorical":
        index = g.node("ArgMax", [z], axis=1, keepdims=0)
        return g.node("Add", [index, g.constant("start", np.int64(head["start"]))])
    if head["kind"] == "raw_box":
        return z
    low, high = arrays["action_low"], arrays["action_high"]
    if head["kind"] == "clipped_box":
        return g.node("Min", [g.node("Max", [z, g.constant("low", low)]), g.constant("high", high)])
    unit = g.node("Add", [g.node("Tanh", [z]), g.constant("one", np.float32(1))])
    unit = g.node("Mul", [unit, g.constant("half", np.float32(0.5))])
    return g.node(
        "Add", [g.node("Mul", [unit, g.constant("span", high - low)]), g.constant("low", low)]
    )


def model_bytes(arrays: dict[str, np.ndarray], source: str) -> bytes:
    """The serialised ONNX model of a policy file's arrays (its JSON in `meta`)."""
    try:
        import onnx
        from onnx import TensorProto, helper
    except ImportError:
        raise UsageError("ONNX export needs the onnx package: pip install 'evolve[onnx]'") from None
    meta: dict[str, Any] = json.loads(arrays["meta"].tobytes())
    if meta["network"]["kind"] != "mlp":
        raise UsageError(
            f"{source}: a {meta['network']['kind']} network exports to .npz only (ONNX: MLPs)"
        )
    if arrays["weight_0"].dtype != np.float32:
        raise UsageError(f"{source}: a float64 MLP exports to .npz only (ONNX: float32 MLPs)")
    g = _Graph()
    h = _seen(g, arrays, meta)
    sizes, activation = meta["network"]["sizes"], meta["network"]["activation"]
    for k in range(len(sizes) - 1):
        h = g.node("MatMul", [h, g.constant(f"weight_{k}", arrays[f"weight_{k}"])])
        h = g.node("Add", [h, g.constant(f"bias_{k}", arrays[f"bias_{k}"])])
        if k < len(sizes) - 2:
            h = g.node(_ACTIVATIONS[activation], [h])
    g.nodes.append(helper.make_node("Identity", [_action(g, h, arrays, meta["head"])], ["action"]))
    discrete = meta["head"]["kind"] in ("binary", "categorical")
    obs_type = helper.np_dtype_to_tensor_dtype(np.dtype(meta["observation"]["dtype"]))
    graph = helper.make_graph(
        g.nodes,
        f"evolve policy of {meta['champion']['run']} on {meta['env']}",
        [helper.make_tensor_value_info("obs", obs_type, ["n", sizes[0]])],
        [
            helper.make_tensor_value_info(
                "action",
                TensorProto.INT64 if discrete else TensorProto.FLOAT,
                ["n"] if discrete else ["n", sizes[-1]],
            )
        ],
        g.constants,
    )
    model = helper.make_model(
        graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="evolve"
    )
    model.metadata_props.add(key="evolve-policy", value=arrays["meta"].tobytes().decode())
    onnx.checker.check_model(model)
    return bytes(model.SerializeToString())
