#!/usr/bin/python3
"""A small numpy evaluator of ONNX graphs: the reference the converter is checked against.

It runs the *original* quantised (QDQ) graphs exactly as the ONNX operator definitions say
(QuantizeLinear rounds half to even and saturates to the zero point's integer type), and the
converted float graphs, for the operators the shipped MobileNets use. It is slow (pure numpy)
and meant for tests, not for matching.

Command line (used by the C++ tests, which decode the images with OpenCV):
  onnx_reference.py MODEL INPUT_RAW N,H,W,C DTYPE OUTPUT_TENSOR OUT_RAW
reads INPUT_RAW as a C-order array of DTYPE (uint8 or float32) with the given shape, feeds it to
the graph's first input (cast to the input's declared type), evaluates up to OUTPUT_TENSOR (any
tensor name of the graph) and writes that tensor as float32, C order, to OUT_RAW; prints the
tensor's shape on stdout.
"""
import sys

import numpy as np
import onnx
from onnx import numpy_helper

_INT_TYPES = {np.dtype(np.uint8): (0, 255), np.dtype(np.int8): (-128, 127),
              np.dtype(np.int32): (-2**31, 2**31 - 1)}


def _attrs(node):
    return {a.name: onnx.helper.get_attribute_value(a) for a in node.attribute}


def _bcast_param(p, axis, ndim):
    """Per-axis quantisation parameter shaped to broadcast along `axis`."""
    p = np.asarray(p)
    if p.ndim == 0:
        return p
    shape = [1] * ndim
    shape[axis] = p.size
    return p.reshape(shape)


def dequantize(x, scale, zero_point=None, axis=1):
    x = np.asarray(x)
    zp = np.zeros((), x.dtype) if zero_point is None else np.asarray(zero_point)
    s = _bcast_param(scale, axis % max(x.ndim, 1), x.ndim).astype(np.float32)
    z = _bcast_param(zp, axis % max(x.ndim, 1), x.ndim).astype(np.float64)
    return ((x.astype(np.float64) - z) * s).astype(np.float32)


def quantize(x, scale, zero_point=None, axis=1):
    x = np.asarray(x, np.float32)
    zp = np.zeros((), np.uint8) if zero_point is None else np.asarray(zero_point)
    lo, hi = _INT_TYPES[zp.dtype]
    s = _bcast_param(scale, axis % max(x.ndim, 1), x.ndim).astype(np.float32)
    z = _bcast_param(zp, axis % max(x.ndim, 1), x.ndim).astype(np.float64)
    q = np.rint(x / s) + z  # np.rint rounds half to even, as ONNX QuantizeLinear does.
    return np.clip(q, lo, hi).astype(zp.dtype)


def _pad_nchw(x, pads, value=0.0):
    nd = x.ndim - 2
    begin, end = pads[:nd], pads[nd:]
    width = [(0, 0), (0, 0)] + [(int(b), int(e)) for b, e in zip(begin, end)]
    return np.pad(x, width, constant_values=value)


def conv(x, w, b, a):
    strides = a.get('strides', [1, 1])
    dil = a.get('dilations', [1, 1])
    group = a.get('group', 1)
    kh, kw = w.shape[2], w.shape[3]
    if a.get('auto_pad', b'NOTSET') not in (b'NOTSET', 'NOTSET'):
        raise NotImplementedError('Conv auto_pad')
    pads = a.get('pads', [0, 0, 0, 0])
    x = _pad_nchw(x.astype(np.float32), pads)
    n, c, h, wd = x.shape
    eh, ew = (kh - 1) * dil[0] + 1, (kw - 1) * dil[1] + 1
    win = np.lib.stride_tricks.sliding_window_view(x, (eh, ew), axis=(2, 3))
    win = win[:, :, ::strides[0], ::strides[1], ::dil[0], ::dil[1]]  # n,c,oh,ow,kh,kw
    m = w.shape[0]
    cg, mg = c // group, m // group
    outs = []
    for g in range(group) if group != c else ():
        xs = win[:, g * cg:(g + 1) * cg]
        ws = w[g * mg:(g + 1) * mg].astype(np.float32)
        outs.append(np.einsum('nchwij,mcij->nmhw', xs, ws, optimize=True))
    if group == c and group > 1:  # Depthwise: one filter set per channel.
        ws = w.reshape(c, mg, kh, kw).astype(np.float32)
        y = np.einsum('nchwij,cmij->ncmhw', win, ws, optimize=True)
        y = y.reshape(n, m, y.shape[3], y.shape[4])
    else:
        y = np.concatenate(outs, axis=1)
    if b is not None:
        y = y + b.reshape(1, -1, 1, 1).astype(np.float32)
    return y.astype(np.float32)


def average_pool(x, a):
    kh, kw = a['kernel_shape']
    strides = a.get('strides', [1, 1])
    pads = a.get('pads', [0, 0, 0, 0])
    if any(pads):
        raise NotImplementedError('AveragePool with pads')
    win = np.lib.stride_tricks.sliding_window_view(x, (kh, kw), axis=(2, 3))
    win = win[:, :, ::strides[0], ::strides[1]]
    return win.mean(axis=(4, 5)).astype(np.float32)


def _input(values, node, i):
    if i >= len(node.input) or node.input[i] == '':
        return None
    return values[node.input[i]]


def run(model, feeds, wanted):
    """Evaluates `model` (onnx.ModelProto) on `feeds` {input name: array} until every tensor in
    `wanted` (list of names) is known; returns {name: array}."""
    g = model.graph
    values = {i.name: numpy_helper.to_array(i) for i in g.initializer}
    values.update(feeds)
    wanted = list(wanted)
    for node in g.node:
        if all(w in values for w in wanted):
            break
        op, a = node.op_type, _attrs(node)
        x = _input(values, node, 0)
        if op == 'DequantizeLinear':
            y = dequantize(x, _input(values, node, 1), _input(values, node, 2), a.get('axis', 1))
        elif op == 'QuantizeLinear':
            y = quantize(x, _input(values, node, 1), _input(values, node, 2), a.get('axis', 1))
        elif op == 'Conv':
            y = conv(x, _input(values, node, 1), _input(values, node, 2), a)
        elif op == 'Transpose':
            y = np.transpose(x, a['perm'])
        elif op == 'AveragePool':
            y = average_pool(x, a)
        elif op == 'GlobalAveragePool':
            y = x.mean(axis=(2, 3), keepdims=True).astype(np.float32)
        elif op == 'Reshape':
            shape = [int(s) for s in _input(values, node, 1)]
            shape = [x.shape[i] if s == 0 else s for i, s in enumerate(shape)]
            y = x.reshape(shape)
        elif op == 'Softmax':
            axis = a.get('axis', -1)
            e = np.exp(x - x.max(axis=axis, keepdims=True))
            y = (e / e.sum(axis=axis, keepdims=True)).astype(np.float32)
        elif op == 'Relu':
            y = np.maximum(x, 0).astype(x.dtype)
        elif op == 'Clip':
            lo = _input(values, node, 1)
            hi = _input(values, node, 2)
            lo = a.get('min', -np.inf) if lo is None else lo
            hi = a.get('max', np.inf) if hi is None else hi
            y = np.clip(x, lo, hi).astype(x.dtype)
        elif op == 'Min':
            y = x
            for i in range(1, len(node.input)):
                y = np.minimum(y, _input(values, node, i))
        elif op == 'Max':
            y = x
            for i in range(1, len(node.input)):
                y = np.maximum(y, _input(values, node, i))
        elif op in ('Add', 'Sub', 'Mul', 'Div'):
            z = _input(values, node, 1)
            y = {'Add': np.add, 'Sub': np.subtract, 'Mul': np.multiply,
                 'Div': np.divide}[op](x, z).astype(np.float32)
        elif op == 'Pad':
            pads = _input(values, node, 1)
            pads = a['pads'] if pads is None else [int(p) for p in pads]
            if a.get('mode', b'constant') not in (b'constant', 'constant'):
                raise NotImplementedError('Pad mode')
            cval = _input(values, node, 2)
            cval = a.get('value', 0.0) if cval is None else cval
            nd = x.ndim
            y = np.pad(x, [(int(pads[i]), int(pads[i + nd])) for i in range(nd)],
                       constant_values=cval)
        elif op == 'Squeeze':
            axes = _input(values, node, 1)
            axes = a.get('axes') if axes is None else [int(v) for v in axes]
            y = np.squeeze(x, axis=tuple(axes)) if axes is not None else np.squeeze(x)
        elif op == 'MatMul':
            y = np.matmul(x.astype(np.float32), _input(values, node, 1).astype(np.float32))
        elif op == 'Identity':
            y = x
        else:
            raise NotImplementedError('operator %s (node %s)' % (op, node.name))
        values[node.output[0]] = y
    missing = [w for w in wanted if w not in values]
    if missing:
        raise KeyError('the graph computes no tensor named %s' % ', '.join(missing))
    return {w: values[w] for w in wanted}


_DTYPES = {onnx.TensorProto.FLOAT: np.float32, onnx.TensorProto.UINT8: np.uint8,
           onnx.TensorProto.INT8: np.int8}


def main(argv):
    if len(argv) != 7:
        sys.stderr.write(__doc__)
        return 2
    model_path, in_path, shape, dtype, tensor, out_path = argv[1:]
    model = onnx.load(model_path)
    shape = [int(s) for s in shape.split(',')]
    x = np.fromfile(in_path, dtype=np.dtype(dtype)).reshape(shape)
    inp = model.graph.input[0]
    x = x.astype(_DTYPES[inp.type.tensor_type.elem_type])
    y = run(model, {inp.name: x}, [tensor])[tensor]
    np.asarray(y, np.float32).tofile(out_path)
    print(','.join(str(d) for d in y.shape))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
