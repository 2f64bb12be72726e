"""A small numpy evaluator of the ONNX operators the exported SMoDP graphs use.

Written from the ONNX operator specifications (default domain, opsets 13 to 17), so that the
export can be checked without an ONNX engine: every operator outside the set below, and
every attribute value the implementation does not handle, is refused with OnnxEvalError
rather than approximated. Float tensors stay float32 as an engine keeps them.
"""

import math

import numpy as np

MIN_OPSET, MAX_OPSET = 13, 17


class OnnxEvalError(ValueError):
    pass


def _attrs(node):
    from onnx import helper
    return {a.name: helper.get_attribute_value(a) for a in node.attribute}


def _only(node, attrs, allowed):
    extra = sorted(set(attrs) - set(allowed))
    if extra:
        raise OnnxEvalError(f"{node.op_type} (node '{node.name}'): attribute '{extra[0]}' is not "
                            f"implemented by onnx_eval")


def _need(node, ok, what):
    if not ok:
        raise OnnxEvalError(f"{node.op_type} (node '{node.name}'): {what} is not implemented "
                            f"by onnx_eval")


def _f32(x):
    return np.asarray(x, dtype=np.float32)


_erf = np.frompyfunc(math.erf, 1, 1)

# ONNX TensorProto element types this evaluator can cast to.
_CAST = {1: np.float32, 2: np.uint8, 6: np.int32, 7: np.int64, 9: np.bool_, 11: np.float64}


def _binary(fn):
    def run(node, a, x, y):
        _only(node, a, ())
        return [fn(x, y)]
    return run


def _unary(fn):
    def run(node, a, x):
        _only(node, a, ())
        return [fn(x)]
    return run


def _axes_input(node, x, axes):
    return [int(v) % x.ndim for v in np.asarray(axes).reshape(-1)]


def op_cast(node, a, x):
    _only(node, a, ("to",))
    _need(node, a["to"] in _CAST, f"cast to element type {a['to']}")
    return [x.astype(_CAST[a["to"]])]


def op_reshape(node, a, x, shape):
    _only(node, a, ("allowzero",))
    _need(node, a.get("allowzero", 0) == 0, "allowzero=1")
    shape = [int(v) for v in shape]
    shape = [x.shape[i] if v == 0 else v for i, v in enumerate(shape)]
    return [x.reshape(shape)]


def op_transpose(node, a, x):
    _only(node, a, ("perm",))
    return [np.ascontiguousarray(np.transpose(x, a.get("perm")))]


def op_gemm(node, a, A, B, C=None):
    _only(node, a, ("alpha", "beta", "transA", "transB"))
    _need(node, A.ndim == 2 and B.ndim == 2, "Gemm on tensors of rank other than 2")
    A = A.T if a.get("transA", 0) else A
    B = B.T if a.get("transB", 0) else B
    y = np.float32(a.get("alpha", 1.0)) * (A @ B)
    if C is not None:
        y = y + np.float32(a.get("beta", 1.0)) * C
    return [_f32(y)]


def op_matmul(node, a, x, y):
    _only(node, a, ())
    return [np.matmul(x, y)]


def op_conv(node, a, x, w, b=None):
    _only(node, a, ("kernel_shape", "strides", "pads", "dilations", "group", "auto_pad"))
    _need(node, a.get("group", 1) == 1, "group != 1")
    _need(node, a.get("auto_pad", b"NOTSET") in (b"NOTSET", "NOTSET"), "auto_pad")
    _need(node, all(d == 1 for d in a.get("dilations", [1, 1])), "dilation != 1")
    _need(node, x.ndim == 4, "a convolution that is not 2-D")
    kh, kw = w.shape[2:]
    sh, sw = a.get("strides", [1, 1])
    pt, pl, pb, pr = a.get("pads", [0, 0, 0, 0])
    n, c, H, W = x.shape
    xp = np.pad(x, ((0, 0), (0, 0), (pt, pb), (pl, pr)))
    oh, ow = (H + pt + pb - kh) // sh + 1, (W + pl + pr - kw) // sw + 1
    cols = np.empty((n, c, kh, kw, oh, ow), dtype=x.dtype)
    for i in range(kh):
        for j in range(kw):
            cols[:, :, i, j] = xp[:, :, i:i + sh * oh:sh, j:j + sw * ow:sw]
    y = np.einsum("nckluv,ockl->nouv", cols, w, optimize=True)
    if b is not None:
        y = y + b[None, :, None, None]
    return [_f32(y)]


def op_average_pool(node, a, x):
    _only(node, a, ("kernel_shape", "strides", "pads", "count_include_pad", "ceil_mode",
                    "auto_pad"))
    _need(node, not any(a.get("pads", [0, 0, 0, 0])), "padding")
    _need(node, a.get("ceil_mode", 0) == 0, "ceil_mode=1")
    _need(node, a.get("auto_pad", b"NOTSET") in (b"NOTSET", "NOTSET"), "auto_pad")
    kh, kw = a["kernel_shape"]
    sh, sw = a.get("strides", [1, 1])
    _need(node, (kh, kw) == (sh, sw) and x.shape[2] % kh == 0 and x.shape[3] % kw == 0,
          "windows that overlap or do not tile the input")
    n, c, H, W = x.shape
    return [_f32(x.reshape(n, c, H // kh, kh, W // kw, kw).mean(axis=(3, 5)))]


def op_reduce_mean(node, a, x):
    _only(node, a, ("axes", "keepdims"))
    axes = tuple(int(v) % x.ndim for v in a.get("axes", range(x.ndim)))
    return [_f32(x.mean(axis=axes, keepdims=bool(a.get("keepdims", 1))))]


def op_reduce_sum(node, a, x, axes=None):
    _only(node, a, ("keepdims", "noop_with_empty_axes"))
    _need(node, a.get("noop_with_empty_axes", 0) == 0, "noop_with_empty_axes=1")
    if axes is None or axes.size == 0:
        ax = tuple(range(x.ndim))
    else:
        ax = tuple(_axes_input(node, x, axes))
    return [x.sum(axis=ax, keepdims=bool(a.get("keepdims", 1))).astype(x.dtype)]


def op_softmax(node, a, x):
    _only(node, a, ("axis",))
    ax = a.get("axis", -1)
    m = x.max(axis=ax, keepdims=True)
    e = np.exp(x - np.where(np.isfinite(m), m, 0))
    return [_f32(e / e.sum(axis=ax, keepdims=True))]


def op_topk(node, a, x, k):
    _only(node, a, ("axis", "largest", "sorted"))
    _need(node, a.get("largest", 1) == 1, "largest=0")
    _need(node, a.get("sorted", 1) == 1, "sorted=0")
    ax = a.get("axis", -1) % x.ndim
    k = int(np.asarray(k).reshape(-1)[0])
    # Equal values keep their index order, the lower index first, as the spec requires.
    order = np.argsort(-x, axis=ax, kind="stable")
    idx = np.take(order, np.arange(k), axis=ax)
    return [np.take_along_axis(x, idx, axis=ax), idx.astype(np.int64)]


def op_erf(node, a, x):
    _only(node, a, ())
    return [_erf(x.astype(np.float64)).astype(x.dtype)]


def op_concat(node, a, *xs):
    _only(node, a, ("axis",))
    return [np.concatenate(xs, axis=a["axis"])]


def op_unsqueeze(node, a, x, axes):
    _only(node, a, ())
    out_rank = x.ndim + axes.size
    y = x
    for ax in sorted(int(v) % out_rank for v in axes.reshape(-1)):
        y = np.expand_dims(y, ax)
    return [y]


def op_squeeze(node, a, x, axes=None):
    _only(node, a, ())
    if axes is None:
        return [np.squeeze(x)]
    ax = tuple(_axes_input(node, x, axes))
    _need(node, all(x.shape[i] == 1 for i in ax), "squeezing an axis whose size is not 1")
    return [np.squeeze(x, axis=ax)]


def op_gather(node, a, x, idx):
    _only(node, a, ("axis",))
    ax = a.get("axis", 0) % x.ndim
    idx = np.asarray(idx).astype(np.int64)
    if idx.size and (idx.min() < -x.shape[ax] or idx.max() >= x.shape[ax]):
        raise OnnxEvalError(f"Gather (node '{node.name}'): index out of range")
    return [np.take(x, idx, axis=ax)]


def op_nonzero(node, a, x):
    _only(node, a, ())
    return [np.array(np.nonzero(x), dtype=np.int64).reshape(x.ndim, -1)]


def op_scatter_nd(node, a, data, indices, updates):
    _only(node, a, ("reduction",))
    _need(node, a.get("reduction", b"none") in (b"none", "none"), "a reduction")
    out = data.copy()
    q = indices.shape[-1]
    flat = indices.reshape(-1, q)
    upd = updates.reshape((flat.shape[0],) + data.shape[q:])
    for i, ix in enumerate(flat):
        out[tuple(ix)] = upd[i]
    return [out]


def op_clip(node, a, x, lo=None, hi=None):
    _only(node, a, ())
    y = x
    if lo is not None:
        y = np.maximum(y, lo)
    if hi is not None:
        y = np.minimum(y, hi)
    return [y.astype(x.dtype)]


def op_layer_norm(node, a, x, scale, bias=None):
    _only(node, a, ("axis", "epsilon", "stash_type"))
    _need(node, len(node.output) == 1, "the Mean and InvStdDev outputs")
    ax = a.get("axis", -1) % x.ndim
    axes = tuple(range(ax, x.ndim))
    mu = x.mean(axis=axes, keepdims=True)
    d = x - mu
    var = (d * d).mean(axis=axes, keepdims=True)
    y = d / np.sqrt(var + np.float32(a.get("epsilon", 1e-5))) * scale
    if bias is not None:
        y = y + bias
    return [_f32(y)]


def op_identity(node, a, x):
    _only(node, a, ())
    return [x]


OPS = {
    "Add": _binary(np.add), "Sub": _binary(np.subtract), "Mul": _binary(np.multiply),
    "Div": _binary(np.divide), "Equal": _binary(np.equal),
    "Relu": _unary(lambda x: np.maximum(x, 0).astype(x.dtype)), "Sqrt": _unary(np.sqrt),
    "Erf": op_erf, "Cast": op_cast, "Reshape": op_reshape, "Transpose": op_transpose,
    "Gemm": op_gemm, "MatMul": op_matmul, "Conv": op_conv, "AveragePool": op_average_pool,
    "ReduceMean": op_reduce_mean, "ReduceSum": op_reduce_sum, "Softmax": op_softmax,
    "TopK": op_topk, "Concat": op_concat, "Unsqueeze": op_unsqueeze, "Squeeze": op_squeeze,
    "Gather": op_gather, "NonZero": op_nonzero, "ScatterND": op_scatter_nd, "Clip": op_clip,
    "LayerNormalization": op_layer_norm, "Identity": op_identity,
}


class Model:
    """An ONNX model (path or ModelProto) ready to run: run({name: array}) -> {name: array}."""

    def __init__(self, model):
        import onnx
        from onnx import numpy_helper
        if isinstance(model, str):
            model = onnx.load(model)
        opsets = {o.domain: o.version for o in model.opset_import}
        extra = sorted(d for d in opsets if d not in ("", "ai.onnx"))
        if extra:
            raise OnnxEvalError(f"operator domain '{extra[0]}' is not implemented by onnx_eval")
        v = opsets.get("", opsets.get("ai.onnx"))
        if v is None or not MIN_OPSET <= v <= MAX_OPSET:
            raise OnnxEvalError(f"opset {v} is outside what onnx_eval implements "
                                f"({MIN_OPSET}..{MAX_OPSET})")
        g = model.graph
        for n in g.node:
            if n.domain not in ("", "ai.onnx") or n.op_type not in OPS:
                raise OnnxEvalError(f"operator '{n.op_type}' (node '{n.name}') is not "
                                    f"implemented by onnx_eval")
        self.graph = g
        self.consts = {t.name: numpy_helper.to_array(t) for t in g.initializer}
        self.input_names = [i.name for i in g.input if i.name not in self.consts]
        self.output_names = [o.name for o in g.output]

    def run(self, feeds, keep=()):
        """Runs every node in order; `keep` names intermediates to return as well."""
        missing = [n for n in self.input_names if n not in feeds]
        if missing:
            raise OnnxEvalError(f"input '{missing[0]}' is not given")
        env = dict(self.consts)
        env.update({k: np.asarray(v) for k, v in feeds.items()})
        for n in self.graph.node:
            args = [env[i] if i else None for i in n.input]
            try:
                outs = OPS[n.op_type](n, _attrs(n), *args)
            except OnnxEvalError:
                raise
            except (ValueError, IndexError, TypeError) as e:
                raise OnnxEvalError(f"{n.op_type} (node '{n.name}'): {e}") from None
            for name, v in zip(n.output, outs):
                if name:
                    env[name] = v
        return {k: env[k] for k in list(self.output_names) + list(keep)}
