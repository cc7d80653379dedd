"""Convert a TF.js graph model (model.json + .bin shards) of plain convolutional ops to ONNX, without TensorFlow.

python models/tfjs_to_onnx.py MODEL.json OUT.onnx [--outputs NAME=NODE ...]   (MODEL.bin beside MODEL.json)

The converter of every model folder whose weights come as a TF.js graph (models/nanodet, models/movenet).
Covers the ops of NanoDet's TF.js graph (an onnx-tf export): Const, Placeholder, Identity, Transpose, Pad,
PadV2, Conv2D, DepthwiseConv2dNative, MaxPool, LeakyRelu, Relu, Relu6, Sigmoid, Add, AddV2, Mul, ConcatV2,
Reshape, SplitV, ResizeBilinear, SparseToDense (constant-folded); and of MoveNet's backbone and heads (a
TF 2 SavedModel export): _FusedConv2D and FusedDepthwiseConv2dNative (BiasAdd, then Relu or Relu6), Sub,
Cast of the input, and a ResizeBilinear to a size computed from its input's Shape (an UpSampling2D: read as
a scale). Shapes and other constant-only subgraphs are evaluated in numpy.

`--outputs NAME=NODE` cuts the graph: only what those nodes need is converted, and each becomes an output
called NAME (MoveNet's heads, before its TF post-processing). Without it, the graph's signature outputs.
An input of unknown height and width stays dynamic in ONNX; an integer input is declared float32 (the
pixels' values are the same).
"""

from __future__ import annotations

import base64
import json
import sys
from pathlib import Path

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

DTYPES = {
    "float32": np.float32,
    "int32": np.int32,
    "float16": np.float16,
    "int64": np.int64,
    "bool": np.bool_,
    "uint8": np.uint8,
}


def load_weights(model_json: Path) -> dict[str, np.ndarray]:
    d = json.loads(model_json.read_text())
    out: dict[str, np.ndarray] = {}
    for group in d["weightsManifest"]:
        data = b"".join((model_json.parent / p).read_bytes() for p in group["paths"])
        off = 0
        for w in group["weights"]:
            shape = [int(s) for s in w["shape"]]
            n = int(np.prod(shape)) if shape else 1
            q = w.get("quantization")
            if q:
                qd = DTYPES[q["dtype"]]
                size = n * np.dtype(qd).itemsize
                raw = np.frombuffer(data, qd, n, off)
                off += size
                if q["dtype"] == "float16":
                    arr = raw.astype(np.float32)
                elif "scale" in q:
                    arr = raw.astype(np.float32) * q["scale"] + q.get("min", 0.0)
                else:
                    arr = raw.astype(np.float32)
                arr = arr.astype(DTYPES[w["dtype"]])
            else:
                dt = DTYPES[w["dtype"]]
                arr = np.frombuffer(data, dt, n, off).copy()
                off += n * np.dtype(dt).itemsize
            out[w["name"]] = arr.reshape(shape)
    return out


def _needed(nodes: list[dict], outputs: list[str]) -> set[str]:
    """The names of the nodes that the given outputs depend on."""
    by_name = {n["name"]: n for n in nodes}
    need: set[str] = set()
    todo = list(outputs)
    while todo:
        name = todo.pop().split("^")[-1].split(":")[0]
        if name in need:
            continue
        if name not in by_name:
            raise SystemExit(f"no node {name!r} in the graph")
        need.add(name)
        todo += [i for i in by_name[name].get("input", []) if not i.startswith("^")]
    return need


def convert(model_json: Path, out: Path, cut: dict[str, str] | None = None) -> None:
    d = json.loads(model_json.read_text())
    nodes = d["modelTopology"]["node"]
    if cut:
        keep = _needed(nodes, list(cut.values()))
        nodes = [n for n in nodes if n["name"] in keep]
    weights = load_weights(model_json)
    consts: dict[str, np.ndarray] = {}
    onnx_nodes: list[onnx.NodeProto] = []
    inits: list[onnx.TensorProto] = []
    inputs, outputs = [], []
    counter = [0]

    def fresh(base: str) -> str:
        counter[0] += 1
        return f"{base}__{counter[0]}"

    def ref(name: str) -> str:
        name = name.split("^")[-1]
        return name[:-2] if name.endswith(":0") else name

    def const_tensor(name: str, value: np.ndarray) -> str:
        inits.append(numpy_helper.from_array(np.asarray(value), name))
        return name

    def materialise(name: str) -> str:
        """A constant used by a real node becomes an initializer once."""
        if name in consts and name not in materialised:
            const_tensor(name, consts[name])
            materialised.add(name)
        return name

    materialised: set[str] = set()
    sig_out = list(cut) if cut else [ref(o["name"]) for o in d["signature"]["outputs"].values()]
    shape_of: dict[str, float | None] = {}  # runtime shapes: Shape(x) -> None, Shape(x)[1:3] * k -> k
    placeholders: set[str] = set()

    def s_attr(n: dict, key: str) -> str:
        return base64.b64decode(n["attr"][key]["s"]).decode()

    for n in nodes:
        op, name = n["op"], n["name"]
        ins = [ref(i) for i in n.get("input", []) if not i.startswith("^")]
        attr = n.get("attr", {})
        if op == "Const":
            if name in weights:
                consts[name] = weights[name]
            else:
                t = attr["value"]["tensor"]
                dims = [int(x.get("size", 0)) for x in t.get("tensorShape", {}).get("dim", [])]
                dt = {"DT_FLOAT": np.float32, "DT_INT32": np.int32, "DT_INT64": np.int64}[t["dtype"]]
                consts[name] = np.zeros(dims, dt)
            continue
        if op == "Placeholder":
            dims: list[int | None] = [int(x["size"]) for x in attr["shape"]["shape"]["dim"]]
            dims = [None if x is not None and x < 0 else x for x in dims]
            inputs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, dims))
            placeholders.add(name)
            continue
        if op == "Shape":
            shape_of[name] = None
            continue
        if op == "StridedSlice" and ins[0] in shape_of:
            shape_of[name] = None
            continue
        if op == "Mul" and ins[0] in shape_of and ins[1] in consts:
            shape_of[name] = float(consts[ins[1]].reshape(-1)[0])
            continue
        if any(i in shape_of for i in ins) and op != "ResizeBilinear":
            raise NotImplementedError(f"op {op} ({name}) on a runtime shape")
        if all(i in consts for i in ins) and op in (
            "SparseToDense",
            "Reshape",
            "Cast",
            "Identity",
            "Add",
            "AddV2",
            "ConcatV2",
            "Mul",
            "Sub",
            "Pack",
            "StridedSlice",
        ):
            consts[name] = _fold(op, [consts[i] for i in ins], attr)
            continue
        if op == "Identity" or (op == "Cast" and ins[0] in placeholders):
            onnx_nodes.append(helper.make_node("Identity", [materialise(ins[0])], [name], name=name))
        elif op == "Transpose":
            perm = [int(x) for x in consts[ins[1]]]
            onnx_nodes.append(helper.make_node("Transpose", [materialise(ins[0])], [name], perm=perm, name=name))
        elif op in ("Pad", "PadV2"):
            pads = consts[ins[1]].astype(np.int64)  # (rank, 2)
            p = const_tensor(fresh(name + "_pads"), np.concatenate([pads[:, 0], pads[:, 1]]))
            args = [materialise(ins[0]), p]
            if op == "PadV2":
                args.append(const_tensor(fresh(name + "_value"), np.asarray(consts[ins[2]], np.float32).reshape(())))
            onnx_nodes.append(helper.make_node("Pad", args, [name], mode="constant", name=name))
        elif op in ("Conv2D", "DepthwiseConv2dNative", "_FusedConv2D", "FusedDepthwiseConv2dNative"):
            fused = [base64.b64decode(x).decode() for x in attr.get("fused_ops", {}).get("list", {}).get("s", [])]
            if fused[:1] not in ([], ["BiasAdd"]) or any(f not in ("Relu", "Relu6") for f in fused[1:]):
                raise NotImplementedError(f"op {op} ({name}) fuses {fused}")
            fmt = s_attr(n, "data_format") if "data_format" in attr else "NHWC"
            assert fmt == "NHWC", fmt
            pad = s_attr(n, "padding")
            strides = [int(x) for x in attr["strides"]["list"]["i"]][1:3]
            dil = [int(x) for x in attr.get("dilations", {}).get("list", {}).get("i", ["1", "1", "1", "1"])][1:3]
            w = consts[ins[1]]  # HWIO (depthwise: H W C M)
            if op in ("Conv2D", "_FusedConv2D"):
                kernel, group = np.transpose(w, (3, 2, 0, 1)), 1
            else:
                h_, w_, c, m = w.shape
                kernel, group = np.transpose(w.reshape(h_, w_, c * m, 1), (2, 3, 0, 1)), c
            k = const_tensor(fresh(name + "_w"), kernel.astype(np.float32))
            x = fresh(name + "_nchw")
            onnx_nodes.append(helper.make_node("Transpose", [materialise(ins[0])], [x], perm=[0, 3, 1, 2]))
            y = fresh(name + "_y")
            kw = {"strides": strides, "dilations": dil, "group": group}
            if pad == "SAME":
                kw["auto_pad"] = "SAME_UPPER"
            conv_in = [x, k]
            if fused:
                conv_in.append(const_tensor(fresh(name + "_b"), consts[ins[2]].astype(np.float32)))
            onnx_nodes.append(helper.make_node("Conv", conv_in, [y], **kw))
            for act in fused[1:]:
                z = fresh(name + "_" + act)
                if act == "Relu":
                    onnx_nodes.append(helper.make_node("Relu", [y], [z]))
                else:
                    lo = const_tensor(fresh(name + "_lo"), np.array(0.0, np.float32))
                    hi = const_tensor(fresh(name + "_hi"), np.array(6.0, np.float32))
                    onnx_nodes.append(helper.make_node("Clip", [y, lo, hi], [z]))
                y = z
            onnx_nodes.append(helper.make_node("Transpose", [y], [name], perm=[0, 2, 3, 1], name=name))
        elif op == "MaxPool":
            ks = [int(x) for x in attr["ksize"]["list"]["i"]][1:3]
            st = [int(x) for x in attr["strides"]["list"]["i"]][1:3]
            pad = s_attr(n, "padding")
            x = fresh(name + "_nchw")
            onnx_nodes.append(helper.make_node("Transpose", [materialise(ins[0])], [x], perm=[0, 3, 1, 2]))
            y = fresh(name + "_y")
            kw = {"kernel_shape": ks, "strides": st}
            if pad == "SAME":
                kw["auto_pad"] = "SAME_UPPER"
            onnx_nodes.append(helper.make_node("MaxPool", [x], [y], **kw))
            onnx_nodes.append(helper.make_node("Transpose", [y], [name], perm=[0, 2, 3, 1], name=name))
        elif op == "LeakyRelu":
            onnx_nodes.append(
                helper.make_node("LeakyRelu", [materialise(ins[0])], [name], alpha=float(attr["alpha"]["f"]), name=name)
            )
        elif op in ("Relu", "Sigmoid"):
            onnx_nodes.append(helper.make_node(op, [materialise(ins[0])], [name], name=name))
        elif op == "Relu6":
            lo = const_tensor(fresh(name + "_lo"), np.array(0.0, np.float32))
            hi = const_tensor(fresh(name + "_hi"), np.array(6.0, np.float32))
            onnx_nodes.append(helper.make_node("Clip", [materialise(ins[0]), lo, hi], [name], name=name))
        elif op in ("Add", "AddV2", "Mul", "Sub"):
            onx = {"Add": "Add", "AddV2": "Add", "Mul": "Mul", "Sub": "Sub"}[op]
            args = [materialise(i) for i in ins]
            for i in ins:
                if i in consts:
                    consts[i] = consts[i].astype(np.float32)
            onnx_nodes.append(helper.make_node(onx, args, [name], name=name))
        elif op == "ConcatV2":
            axis = int(consts[ins[-1]])
            onnx_nodes.append(
                helper.make_node("Concat", [materialise(i) for i in ins[:-1]], [name], axis=axis, name=name)
            )
        elif op == "Reshape":
            shape = const_tensor(fresh(name + "_shape"), consts[ins[1]].astype(np.int64))
            onnx_nodes.append(helper.make_node("Reshape", [materialise(ins[0]), shape], [name], name=name))
        elif op == "SplitV":
            sizes = consts[ins[1]].astype(np.int64)
            axis = int(consts[ins[2]])
            outs = [name] + [f"{name}:{k}" for k in range(1, len(sizes))]
            sp = const_tensor(fresh(name + "_split"), sizes)
            onnx_nodes.append(helper.make_node("Split", [materialise(ins[0]), sp], outs, axis=axis, name=name))
        elif op == "ResizeBilinear" and ins[1] in shape_of:
            scale = shape_of[ins[1]]
            if scale is None:
                raise NotImplementedError(f"op {op} ({name}): a size from a shape that is not scaled")
            x = fresh(name + "_nchw")
            onnx_nodes.append(helper.make_node("Transpose", [materialise(ins[0])], [x], perm=[0, 3, 1, 2]))
            y = fresh(name + "_y")
            half = bool(attr.get("half_pixel_centers", {}).get("b", False))
            scales = const_tensor(fresh(name + "_scales"), np.array([1, 1, scale, scale], np.float32))
            onnx_nodes.append(
                helper.make_node(
                    "Resize",
                    [x, "", scales],
                    [y],
                    mode="linear",
                    coordinate_transformation_mode="half_pixel" if half else "asymmetric",
                )
            )
            onnx_nodes.append(helper.make_node("Transpose", [y], [name], perm=[0, 2, 3, 1], name=name))
        elif op == "ResizeBilinear":
            size = consts[ins[1]].astype(np.int64)  # (h, w) on NHWC
            x = fresh(name + "_nchw")
            onnx_nodes.append(helper.make_node("Transpose", [materialise(ins[0])], [x], perm=[0, 3, 1, 2]))
            sizes = fresh(name + "_sizes")
            shape = fresh(name + "_shape")
            onnx_nodes.append(helper.make_node("Shape", [x], [shape]))
            nc = fresh(name + "_nc")
            onnx_nodes.append(
                helper.make_node(
                    "Slice",
                    [
                        shape,
                        const_tensor(fresh("s0"), np.array([0], np.int64)),
                        const_tensor(fresh("s2"), np.array([2], np.int64)),
                    ],
                    [nc],
                )
            )
            onnx_nodes.append(
                helper.make_node("Concat", [nc, const_tensor(fresh(name + "_hw"), size)], [sizes], axis=0)
            )
            y = fresh(name + "_y")
            half = bool(attr.get("half_pixel_centers", {}).get("b", False))
            align = bool(attr.get("align_corners", {}).get("b", False))
            mode = "half_pixel" if half else ("align_corners" if align else "asymmetric")
            onnx_nodes.append(
                helper.make_node("Resize", [x, "", "", sizes], [y], mode="linear", coordinate_transformation_mode=mode)
            )
            onnx_nodes.append(helper.make_node("Transpose", [y], [name], perm=[0, 2, 3, 1], name=name))
        else:
            raise NotImplementedError(f"op {op} ({name}) inputs {ins}")
    if cut:
        # a cut at one of the signature's outputs keeps its declared shape (BlazePose's (N, 195) landmarks);
        # elsewhere in the graph, four unknown dimensions (MoveNet's heads)
        declared = {
            ref(o["name"]): [int(d["size"]) if int(d["size"]) > 0 else None for d in o["tensorShape"]["dim"]]
            for o in d["signature"]["outputs"].values()
            if "tensorShape" in o
        }
        for out_name, node in cut.items():
            onnx_nodes.append(helper.make_node("Identity", [ref(node)], [out_name], name=out_name))
            dims = declared.get(ref(node), [None, None, None, None])
            outputs.append(helper.make_tensor_value_info(out_name, TensorProto.FLOAT, dims))
    else:
        for o in sig_out:
            outputs.append(helper.make_tensor_value_info(o, TensorProto.FLOAT, [None, None, None]))
    graph = helper.make_graph(onnx_nodes, "converted", inputs, outputs, inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, out)


def _fold(op: str, vals: list[np.ndarray], attr: dict) -> np.ndarray:
    if op == "SparseToDense":
        idx, shape, values, default = vals
        out = np.full(shape.astype(np.int64), default, dtype=values.dtype if values.size else default.dtype)
        if idx.size:
            out[tuple(idx.T.astype(np.int64))] = values
        return out
    if op == "Reshape":
        return vals[0].reshape(vals[1].astype(np.int64))
    if op == "Identity":
        return vals[0]
    if op in ("Add", "AddV2"):
        return vals[0] + vals[1]
    if op == "Mul":
        return vals[0] * vals[1]
    if op == "Sub":
        return vals[0] - vals[1]
    if op == "ConcatV2":
        return np.concatenate(vals[:-1], axis=int(vals[-1]))
    if op == "Cast":
        return vals[0]
    raise NotImplementedError(op)


def _compose(p: list[int], q: list[int]) -> list[int]:
    """perm of Transpose(q) applied after Transpose(p)."""
    return [p[i] for i in q]


def simplify_transposes(model: onnx.ModelProto) -> onnx.ModelProto:
    """Drop Transpose pairs that cancel, directly or around a layout-free op (Pad, LeakyRelu, Relu, Clip,
    Sigmoid): what converting a NCHW graph through TF's NHWC ops leaves behind."""
    g = model.graph
    inits = {t.name: t for t in g.initializer}
    outputs = {o.name for o in g.output}
    changed = True
    while changed:
        changed = False
        consumers: dict[str, list[onnx.NodeProto]] = {}
        for n in g.node:
            for i in n.input:
                consumers.setdefault(i, []).append(n)
        producer = {o: n for n in g.node for o in n.output}

        def perm(n: onnx.NodeProto) -> list[int]:
            return list(next(a for a in n.attribute if a.name == "perm").ints)

        def rename(old: str, new: str) -> None:
            for n in g.node:
                for k, i in enumerate(n.input):
                    if i == old:
                        n.input[k] = new

        for tb in list(g.node):
            if tb.op_type != "Transpose" or tb.output[0] in outputs:
                continue
            src = producer.get(tb.input[0])
            if src is None:
                continue
            if src.op_type == "Transpose" and _compose(perm(src), perm(tb)) == list(range(len(perm(tb)))):
                rename(tb.output[0], src.input[0])
                g.node.remove(tb)
                if not any(src.output[0] in n.input for n in g.node) and src.output[0] not in outputs:
                    g.node.remove(src)
                changed = True
                break
            if src.op_type in ("Pad", "LeakyRelu", "Relu", "Clip", "Sigmoid") and len(consumers[src.output[0]]) == 1:
                ta = producer.get(src.input[0])
                if ta is None or ta.op_type != "Transpose" or len(consumers[ta.output[0]]) != 1:
                    continue
                if _compose(perm(ta), perm(tb)) != list(range(len(perm(tb)))):
                    continue
                p = perm(ta)  # src works in ta's output layout; move it to ta's input layout
                if src.op_type == "Pad":
                    pads = numpy_helper.to_array(inits[src.input[1]])
                    r = len(p)
                    begin, end = pads[:r], pads[r:]
                    nb, ne = np.zeros(r, np.int64), np.zeros(r, np.int64)
                    for k in range(r):
                        nb[p[k]], ne[p[k]] = begin[k], end[k]
                    new = numpy_helper.from_array(np.concatenate([nb, ne]), src.input[1] + "_p")
                    g.initializer.append(new)
                    inits[new.name] = new
                    src.input[1] = new.name
                src.input[0] = ta.input[0]
                rename(tb.output[0], src.output[0])
                g.node.remove(tb)
                g.node.remove(ta)
                changed = True
                break
    return model


def main(argv: list[str]) -> int:
    import argparse

    p = argparse.ArgumentParser(description="TF.js graph model -> ONNX (no TensorFlow), NCHW transposes folded")
    p.add_argument("model_json", type=Path, help="the TF.js model.json (its weight shards beside it)")
    p.add_argument("out", type=Path, help="the .onnx to write")
    p.add_argument(
        "--outputs",
        nargs="+",
        default=[],
        metavar="NAME=NODE",
        help="convert only what these nodes need; each becomes an output called NAME",
    )
    args = p.parse_args(argv)
    cut = {}
    for item in args.outputs:
        out_name, sep, node = item.partition("=")
        if not sep or not out_name or not node:
            p.error(f"--outputs takes NAME=NODE, got {item!r}")
        cut[out_name] = node
    convert(args.model_json, args.out, cut or None)
    model = simplify_transposes(onnx.load(args.out))
    onnx.checker.check_model(model)
    onnx.save(model, args.out)
    print("wrote", args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
