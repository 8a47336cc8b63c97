"""Many messages of one type at once: CDR payloads built with numpy, byte for byte what
rosbags' serializer writes.

The messages of one topic of a run share one layout: the same strings (frame ids, joint
names) and sequence lengths, only the numbers differ. :func:`layout` walks the type
store's field definitions over a template message (made by :mod:`flatfloor.ros.codec`)
to find where each number sits in its CDR bytes (XCDR1, little endian, as ROS 2 sends
them); :meth:`Layout.pack` copies the template's bytes N times and writes each given
column into its place. Fields not given keep the template's value (the constant zeros
of a planar pose, an unknown covariance). Writing a bag's ~200k messages this way takes
a fraction of a second instead of serialising each message object.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from rosbags.typesys.store import Nodetype

from flatfloor.ros.typestore import typestore

__all__ = ["Layout", "layout"]

_PRIMITIVES = {
    "bool": "u1", "byte": "u1", "char": "u1", "int8": "i1", "uint8": "u1", "int16": "<i2", "uint16": "<u2",
    "int32": "<i4", "uint32": "<u4", "int64": "<i8", "uint64": "<u8", "float32": "<f4", "float64": "<f8",
}
_ENCAPSULATION = 4  # CDR_LE header; alignment counts from the byte after it


@dataclass(frozen=True)
class Layout:
    """The CDR layout of one message type with fixed strings and sequence lengths.

    Attributes
    ----------
    msgtype : str
    template : bytes
        The serialised template message (encapsulation header included).
    fields : mapping
        ``path -> (offset, dtype, count)`` of every number (``header.stamp.sec``,
        ``pose.pose.position.x``; arrays and sequences of numbers as one path).
    """

    msgtype: str
    template: bytes
    fields: Mapping[str, tuple[int, str, int]]

    @property
    def size(self) -> int:
        return len(self.template)

    def pack(self, n: int, columns: Mapping[str, np.ndarray]) -> np.ndarray:
        """``n`` payloads, shape ``(n, size)`` uint8: the template's bytes with each
        ``columns[path]`` (``(n,)``, or ``(n, count)`` for an array field) written in."""
        unknown = sorted(set(columns) - set(self.fields))
        if unknown:
            raise KeyError(f"{self.msgtype}: no numeric field(s) {unknown}; fields: {sorted(self.fields)}")
        out = np.empty((n, self.size), dtype=np.uint8)
        out[:] = np.frombuffer(self.template, dtype=np.uint8)
        if not columns:
            return out
        names = list(columns)
        view_dtype = np.dtype({
            "names": names,
            "formats": [(self.fields[k][1], (self.fields[k][2],)) if self.fields[k][2] != 1 else self.fields[k][1]
                        for k in names],
            "offsets": [self.fields[k][0] for k in names],
            "itemsize": self.size,
        })
        view = out.view(view_dtype).reshape(n)
        for name in names:
            count = self.fields[name][2]
            value = np.asarray(columns[name])
            view[name] = value.reshape(n, count) if count != 1 else value.reshape(n)
        return out


def layout(msgtype: str, template) -> Layout:
    """The layout of ``msgtype`` with the strings and sequence lengths of ``template``
    (a rosbags message of that type); checked against rosbags' own bytes."""
    store = typestore()
    data = bytes(store.serialize_cdr(template, msgtype))
    fields: dict[str, tuple[int, str, int]] = {}
    end = _walk(store, msgtype, template, 0, "", fields)
    if end + _ENCAPSULATION != len(data):
        raise ValueError(f"{msgtype}: layout walk ends at {end + _ENCAPSULATION} bytes, rosbags wrote {len(data)}")
    return Layout(msgtype, data, fields)


def _align(pos: int, size: int) -> int:
    return pos + (-pos % size)


def _walk(store, msgtype: str, value, pos: int, prefix: str, fields: dict) -> int:
    """Record the numbers of ``value`` (of ``msgtype``) from CDR position ``pos``
    (after the encapsulation header); returns the position after it."""
    for name, (kind, detail) in store.fielddefs[msgtype][1]:
        path = f"{prefix}{name}"
        item = getattr(value, name)
        if kind == Nodetype.NAME:
            pos = _walk(store, detail, item, pos, path + ".", fields)
        elif kind == Nodetype.BASE:
            pos = _base(detail[0], item, pos, path, fields, 1)
        elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            (sub_kind, sub_detail), _ = detail
            count = len(item)
            if kind == Nodetype.SEQUENCE:
                pos = _align(pos, 4) + 4
            if sub_kind == Nodetype.BASE and sub_detail[0] != "string":
                if count:
                    pos = _base(sub_detail[0], item, pos, path, fields, count)
            else:
                for k, element in enumerate(item):
                    if sub_kind == Nodetype.NAME:
                        pos = _walk(store, sub_detail, element, pos, f"{path}[{k}].", fields)
                    else:
                        pos = _base(sub_detail[0], element, pos, f"{path}[{k}]", fields, 1)
        else:  # pragma: no cover - rosbags has no other node types
            raise ValueError(f"{msgtype}.{name}: unknown field kind {kind}")
    return pos


def _base(typename: str, item, pos: int, path: str, fields: dict, count: int) -> int:
    if typename == "string":
        return _align(pos, 4) + 4 + len(str(item).encode()) + 1
    dtype = _PRIMITIVES[typename]
    size = np.dtype(dtype).itemsize
    pos = _align(pos, size)
    fields[path] = (_ENCAPSULATION + pos, dtype, count)
    return pos + size * count
