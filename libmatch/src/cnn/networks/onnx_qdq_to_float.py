#!/usr/bin/python3
"""Converts a quantised (QDQ) ONNX classifier into a plain float32 ONNX graph that OpenCV 4.6's
DNN module loads, optionally cut at a named tensor.

  onnx_qdq_to_float.py IN.onnx OUT.onnx [--cut TENSOR] [--input-float]

What it does (every rewrite keeps the network's function; the test in
tests/match/cnn/cnn_network_test.cc checks the outputs against onnx_reference.py run on the
original graph):
  * DequantizeLinear of a stored integer tensor (weights, biases, constants) becomes a float32
    initializer holding (q - zero_point) * scale.
  * QuantizeLinear on an activation becomes Clip(min, max) to the range its integer type can
    represent, (qmin - zero_point) * scale .. (qmax - zero_point) * scale, and the matching
    DequantizeLinear (possibly after shape-only nodes such as Reshape) is dropped. The rounding
    to the quantisation grid is not kept: that is the quantisation error the test allows for.
  * The graph input: if it is an integer tensor that is dequantised (MobileNetV1's uint8
    input, through a Transpose), it becomes a float32 input in the dequantised units and the
    affine map (x - zero_point) * scale is reported, for the extractor's `mean` and `scale`.
  * Node forms OpenCV 4.6 refuses are rewritten to their opset-10 forms: Clip with min/max as
    inputs -> attributes; Min against a constant that is one value -> Clip(max), against a
    per-channel constant c -> x - Relu(x - c); Squeeze with
    axes as an input -> attribute; Pad with pads as an input -> attribute. The model is
    declared as opset 10 (every operator left is valid there).
  * --cut TENSOR makes TENSOR (a tensor name of the original graph, e.g.
    MobilenetV1/MobilenetV1/Conv2d_13_pointwise/Relu6_dequant, or its converted name) the only
    output and drops everything it does not need. The spatial input size is left open
    (dim_params H and W), since a network cut at a convolutional layer accepts other sizes.
Prints one JSON line: input name, layout, the input affine map, output name and parameter
count. Output is written to OUT.onnx.tmp and renamed (atomic). The written bytes are
deterministic for a given input and onnx version.
"""
import argparse
import json
import os
import sys

import numpy as np
import onnx
from onnx import helper, numpy_helper

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import onnx_reference  # noqa: E402

_INT_RANGE = {np.dtype(np.uint8): (0, 255), np.dtype(np.int8): (-128, 127)}
# Nodes between a QuantizeLinear and its DequantizeLinear that only move values around.
_SHAPE_ONLY = {'Reshape', 'Transpose', 'Squeeze', 'Unsqueeze', 'Flatten', 'Identity'}


class ConversionError(Exception):
    pass


def _attrs(node):
    return {a.name: helper.get_attribute_value(a) for a in node.attribute}


def convert(model, cut=None, input_float=True):
    g = model.graph
    init = {i.name: numpy_helper.to_array(i) for i in g.initializer}
    nodes = list(g.node)
    graph_inputs = {i.name for i in g.input}
    rename = {}  # Removed tensor -> tensor that now carries its values.
    new_init = {}  # name -> float32 array
    out_nodes = []
    report = {}

    def src(name):
        while name in rename:
            name = rename[name]
        return name

    def const(name):
        name = src(name)
        if name in new_init:
            return new_init[name]
        if name in init:
            return init[name]
        return None

    # Which tensors are produced by the integer-typed input (through shape-only nodes).
    int_input = None
    for i in g.input:
        if i.name in init:
            continue
        et = i.type.tensor_type.elem_type
        if et in (onnx.TensorProto.UINT8, onnx.TensorProto.INT8):
            int_input = i.name
    int_tensors = {int_input} if int_input else set()
    quantised = set()  # Tensors holding integer codes of an activation.

    for node in nodes:
        op, a = node.op_type, _attrs(node)
        ins = [src(x) if x else x for x in node.input]
        if op == 'DequantizeLinear':
            scale, zp = const(ins[1]), (const(ins[2]) if len(ins) > 2 and ins[2] else None)
            if scale is None:
                raise ConversionError('%s: DequantizeLinear with a computed scale' % node.name)
            if ins[0] in init and ins[0] not in new_init:
                new_init[node.output[0]] = onnx_reference.dequantize(
                    init[ins[0]], scale, zp, a.get('axis', 1))
                continue
            if ins[0] in quantised:
                rename[node.output[0]] = ins[0]  # The Clip that replaced the Q already ran.
                continue
            if ins[0] in int_tensors:
                if not np.isscalar(scale) and np.asarray(scale).size != 1:
                    raise ConversionError('%s: per-channel input dequantisation' % node.name)
                report['input_zero_point'] = float(np.asarray(zp if zp is not None else 0))
                report['input_scale'] = float(np.asarray(scale))
                rename[node.output[0]] = ins[0]
                continue
            raise ConversionError('%s: DequantizeLinear of %s, which is neither a stored tensor '
                                  'nor a quantised activation' % (node.name, ins[0]))
        if op == 'QuantizeLinear':
            scale, zp = const(ins[1]), const(ins[2]) if len(ins) > 2 and ins[2] else None
            zp = np.asarray(zp if zp is not None else np.uint8(0))
            if scale is None or np.asarray(scale).size != 1 or zp.size != 1:
                raise ConversionError('%s: only per-tensor activation quantisation is supported'
                                      % node.name)
            lo, hi = _INT_RANGE[zp.dtype]
            s, z = float(np.asarray(scale)), float(zp)
            # Named after its output, so that a layer is asked for by its tensor name.
            out_nodes.append(helper.make_node('Clip', [ins[0]], [node.output[0]],
                                              name=node.output[0],
                                              min=float(np.float32((lo - z) * s)),
                                              max=float(np.float32((hi - z) * s))))
            quantised.add(node.output[0])
            continue
        if op in _SHAPE_ONLY and ins and ins[0] in quantised | int_tensors:
            (quantised if ins[0] in quantised else int_tensors).add(node.output[0])
        if op == 'Clip' and len(ins) > 1:
            lo = const(ins[1]) if len(ins) > 1 and ins[1] else None
            hi = const(ins[2]) if len(ins) > 2 and ins[2] else None
            kw = {}
            if lo is not None:
                kw['min'] = float(np.asarray(lo))
            if hi is not None:
                kw['max'] = float(np.asarray(hi))
            out_nodes.append(helper.make_node('Clip', [ins[0]], list(node.output), name=node.name,
                                              **kw))
            continue
        if op == 'Min' and len(ins) == 2 and const(ins[1]) is not None:
            c = np.asarray(const(ins[1]))
            if not np.all(c == c.ravel()[0]):
                # min(x, c) = x - relu(x - c), in operators OpenCV 4.6 has for any shape of c.
                cname = node.output[0] + '/min_const'
                new_init[cname] = c.astype(np.float32)
                t1, t2 = node.output[0] + '/over', node.output[0] + '/excess'
                out_nodes += [
                    helper.make_node('Sub', [ins[0], cname], [t1], name=t1),
                    helper.make_node('Relu', [t1], [t2], name=t2),
                    helper.make_node('Sub', [ins[0], t2], list(node.output), name=node.name)]
                continue
            out_nodes.append(helper.make_node('Clip', [ins[0]], list(node.output), name=node.name,
                                              max=float(c.ravel()[0])))
            continue
        if op == 'Squeeze' and len(ins) > 1:
            axes = [int(v) for v in const(ins[1])]
            out_nodes.append(helper.make_node('Squeeze', [ins[0]], list(node.output),
                                              name=node.name, axes=axes))
            continue
        if op == 'Pad' and len(ins) > 1:
            pads = [int(v) for v in const(ins[1])]
            value = float(np.asarray(const(ins[2]))) if len(ins) > 2 and ins[2] else 0.0
            mode = a.get('mode', b'constant')
            out_nodes.append(helper.make_node('Pad', [ins[0]], list(node.output), name=node.name,
                                              pads=pads, value=value, mode=mode))
            continue
        if op in ('QLinearConv', 'QLinearMatMul', 'ConvInteger', 'MatMulInteger'):
            raise ConversionError('%s: operator %s is not supported' % (node.name, op))
        new = helper.make_node(op, ins, list(node.output), name=node.name)
        new.attribute.extend(node.attribute)
        out_nodes.append(new)

    # Outputs.
    if cut is not None:
        target = src(cut)
        produced = {o for n in out_nodes for o in n.output} | graph_inputs
        if target not in produced:
            raise ConversionError('the graph has no tensor named %s' % cut)
    else:
        target = src(g.output[0].name)
    # Keep only what the target needs.
    needed, keep = {target}, []
    for n in reversed(out_nodes):
        if any(o in needed for o in n.output):
            keep.append(n)
            needed.update(x for x in n.input if x)
    keep.reverse()

    in_info = g.input[0]
    in_name = in_info.name
    dims = [d.dim_value if d.HasField('dim_value') else d.dim_param
            for d in in_info.type.tensor_type.shape.dim]
    layout = 'nhwc' if len(dims) == 4 and dims[3] in (1, 3) else 'nchw'
    if cut is not None and len(dims) == 4:
        dims = [1, 'H', 'W', dims[3]] if layout == 'nhwc' else [1, dims[1], 'H', 'W']
    else:
        dims = [1 if not isinstance(d, int) or d == 0 else d for d in dims]
    inputs = [helper.make_tensor_value_info(in_name, onnx.TensorProto.FLOAT, dims)]
    # The output's rank, from one reference run of the original graph at its own input size.
    probe_shape = [d.dim_value or 1 for d in in_info.type.tensor_type.shape.dim]
    probe_type = onnx_reference._DTYPES[in_info.type.tensor_type.elem_type]
    probe_name = cut if cut is not None else g.output[0].name
    rank = onnx_reference.run(model, {in_name: np.zeros(probe_shape, probe_type)},
                              [probe_name])[probe_name].ndim
    outputs = [helper.make_tensor_value_info(target, onnx.TensorProto.FLOAT,
                                             ['d%d' % i for i in range(rank)])]
    produced = {o for n in keep for o in n.output}
    used = sorted({x for n in keep for x in n.input if x} - produced - {in_name})
    tensors = []
    for name in used:
        if name in new_init:
            tensors.append(numpy_helper.from_array(new_init[name].astype(np.float32), name))
        elif name in init:
            arr = init[name]
            tensors.append(numpy_helper.from_array(arr, name))
        else:
            raise ConversionError('tensor %s is used but never computed' % name)
    graph = helper.make_graph(keep, g.name or 'converted', inputs, outputs, tensors)
    out = helper.make_model(graph, producer_name='mpr onnx_qdq_to_float.py',
                            opset_imports=[helper.make_opsetid('', 10)])
    out.ir_version = 5
    onnx.checker.check_model(out)
    params = sum(int(np.prod(t.dims)) for t in tensors)
    report.update({'input': in_name, 'layout': layout, 'output': target, 'parameters': params})
    return out, report


def main(argv):
    p = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    p.add_argument('input')
    p.add_argument('output')
    p.add_argument('--cut', help='tensor to make the only output')
    args = p.parse_args(argv[1:])
    try:
        model = onnx.load(args.input)
    except Exception as e:  # onnx raises DecodeError and others.
        sys.stderr.write('error: %s: not an ONNX model (%s)\n' % (args.input, e))
        return 1
    try:
        out, report = convert(model, args.cut)
    except (ConversionError, onnx.checker.ValidationError, NotImplementedError) as e:
        sys.stderr.write('error: %s: %s\n' % (args.input, e))
        return 1
    tmp = args.output + '.tmp'
    with open(tmp, 'wb') as f:
        f.write(out.SerializeToString())
    os.replace(tmp, args.output)
    print(json.dumps(report, sort_keys=True))
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
