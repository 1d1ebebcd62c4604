"""JSON Schemas of the Foxglove messages the recorder writes, exactly named as Foxglove names them.

Written from Foxglove's message documentation (docs.foxglove.dev, "Message schemas";
the reference definitions live in the MIT-licensed foxglove/schemas repository), field for
field: ``foxglove.FrameTransforms``, ``foxglove.SceneUpdate`` and ``foxglove.Log``. Foxglove
recognises a channel by its schema *name* and decodes JSON by field names, so names and field
layout are what matter; the schemas are built from small parts here rather than vendored so
they stay readable. ``strict=True`` adds ``additionalProperties: false`` everywhere: what the
tests validate against, so a misspelt field fails instead of being ignored.

Times are ``{"sec", "nsec"}`` objects, enums integers, bytes base64 strings (Foxglove's JSON
encoding rules).
"""

from __future__ import annotations

import copy
from typing import Any

FRAME_TRANSFORMS = "foxglove.FrameTransforms"
SCENE_UPDATE = "foxglove.SceneUpdate"
LOG = "foxglove.Log"
SCHEMA_NAMES = (FRAME_TRANSFORMS, SCENE_UPDATE, LOG)

# Foxglove's enums as the integers its JSON encoding uses.
LOG_LEVEL = {"UNKNOWN": 0, "DEBUG": 1, "INFO": 2, "WARNING": 3, "ERROR": 4, "FATAL": 5}
LINE_TYPE = {"LINE_STRIP": 0, "LINE_LOOP": 1, "LINE_LIST": 2}
DELETION_TYPE = {"MATCHING_ID": 0, "ALL": 1}

Schema = dict[str, Any]


def _obj(title: str, description: str, properties: dict[str, Schema]) -> Schema:
    return {"title": title, "description": description, "type": "object", "properties": properties}


def _num(description: str) -> Schema:
    return {"type": "number", "description": description}


def _str(description: str) -> Schema:
    return {"type": "string", "description": description}


def _bool(description: str) -> Schema:
    return {"type": "boolean", "description": description}


def _array(items: Schema, description: str) -> Schema:
    return {"type": "array", "items": items, "description": description}


def _enum(title: str, description: str, values: dict[str, int]) -> Schema:
    return {
        "title": title,
        "description": description,
        "oneOf": [{"title": name, "const": value} for name, value in values.items()],
    }


def _time(description: str) -> Schema:
    return {
        "type": "object",
        "title": "time",
        "description": description,
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
    }


def _duration(description: str) -> Schema:
    return {
        "type": "object",
        "title": "duration",
        "description": description,
        "properties": {
            "sec": {"type": "integer"},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
        },
    }


def _vector3(description: str) -> Schema:
    return _obj(
        "foxglove.Vector3",
        description,
        {axis: _num(f"{axis} coordinate length") for axis in "xyz"},
    )


def _point3(description: str = "A point representing a position in 3D space") -> Schema:
    return _obj(
        "foxglove.Point3",
        description,
        {axis: _num(f"{axis} coordinate position") for axis in "xyz"},
    )


def _quaternion(description: str) -> Schema:
    return _obj("foxglove.Quaternion", description, {c: _num(f"{c} value") for c in "xyzw"})


def _pose(description: str) -> Schema:
    return _obj(
        "foxglove.Pose",
        description,
        {
            "position": _vector3("Point denoting position in 3D space"),
            "orientation": _quaternion("Quaternion denoting orientation in 3D space"),
        },
    )


def _color(description: str = "A color in RGBA format") -> Schema:
    names = {"r": "Red", "g": "Green", "b": "Blue", "a": "Alpha"}
    return _obj(
        "foxglove.Color",
        description,
        {c: _num(f"{name} value between 0 and 1") for c, name in names.items()},
    )


def _indices() -> Schema:
    return _array(
        {"type": "integer", "minimum": 0},
        "Indices into the `points` and `colors` attribute arrays",
    )


def frame_transform_schema() -> Schema:
    """``foxglove.FrameTransform``: one parent-to-child transform."""
    return _obj(
        "foxglove.FrameTransform",
        "A transform between two reference frames in 3D space",
        {
            "timestamp": _time("Timestamp of transform"),
            "parent_frame_id": _str("Name of the parent frame"),
            "child_frame_id": _str("Name of the child frame"),
            "translation": _vector3("Translation component of the transform"),
            "rotation": _quaternion("Rotation component of the transform"),
        },
    )


def frame_transforms_schema() -> Schema:
    """``foxglove.FrameTransforms``: an array of parent-to-child transforms."""
    return _obj(
        FRAME_TRANSFORMS,
        "An array of FrameTransform messages",
        {"transforms": _array(frame_transform_schema(), "Array of transforms")},
    )


def _arrow() -> Schema:
    """``foxglove.ArrowPrimitive``."""
    return _obj(
        "foxglove.ArrowPrimitive",
        "A primitive representing an arrow",
        {
            "pose": _pose("Position of the arrow's tail and orientation of the arrow"),
            "shaft_length": _num("Length of the arrow shaft"),
            "shaft_diameter": _num("Diameter of the arrow shaft"),
            "head_length": _num("Length of the arrow head"),
            "head_diameter": _num("Diameter of the arrow head"),
            "color": _color("Color of the arrow"),
        },
    )


def _cube() -> Schema:
    """``foxglove.CubePrimitive``."""
    return _obj(
        "foxglove.CubePrimitive",
        "A primitive representing a cube or rectangular prism",
        {
            "pose": _pose("Position of the center of the cube and orientation of the cube"),
            "size": _vector3("Size of the cube along each axis"),
            "color": _color("Color of the cube"),
        },
    )


def _sphere() -> Schema:
    """``foxglove.SpherePrimitive``."""
    return _obj(
        "foxglove.SpherePrimitive",
        "A primitive representing a sphere or ellipsoid",
        {
            "pose": _pose("Position of the center of the sphere and orientation of the sphere"),
            "size": _vector3("Size (diameter) of the sphere along each axis"),
            "color": _color("Color of the sphere"),
        },
    )


def _cylinder() -> Schema:
    """``foxglove.CylinderPrimitive``."""
    return _obj(
        "foxglove.CylinderPrimitive",
        "A primitive representing a cylinder, elliptic cylinder, or truncated cone",
        {
            "pose": _pose("Position of the center of the cylinder and orientation"),
            "size": _vector3("Size of the cylinder's bounding box"),
            "bottom_scale": _num("0-1, ratio of the diameter of the cylinder's bottom face"),
            "top_scale": _num("0-1, ratio of the diameter of the cylinder's top face"),
            "color": _color("Color of the cylinder"),
        },
    )


def _line() -> Schema:
    """``foxglove.LinePrimitive``."""
    return _obj(
        "foxglove.LinePrimitive",
        "A primitive representing a series of points connected by lines",
        {
            "type": _enum("foxglove.LineType", "Drawing primitive to use for lines", LINE_TYPE),
            "pose": _pose("Origin of lines relative to reference frame"),
            "thickness": _num("Line thickness"),
            "scale_invariant": _bool("Whether `thickness` is in screen pixels (true)"),
            "points": _array(_point3(), "Points along the line"),
            "color": _color("Solid color to use for the whole line"),
            "colors": _array(_color(), "Per-point colors"),
            "indices": _indices(),
        },
    )


def _triangles() -> Schema:
    """``foxglove.TriangleListPrimitive``."""
    return _obj(
        "foxglove.TriangleListPrimitive",
        "A primitive representing a set of triangles or a surface tiled by triangles",
        {
            "pose": _pose("Origin of triangles relative to reference frame"),
            "points": _array(_point3(), "Vertices to use for triangles, as triples"),
            "color": _color("Solid color to use for the whole shape"),
            "colors": _array(_color(), "Per-vertex colors"),
            "indices": _indices(),
        },
    )


def _text() -> Schema:
    """``foxglove.TextPrimitive``."""
    return _obj(
        "foxglove.TextPrimitive",
        "A primitive representing a text label",
        {
            "pose": _pose("Position of the center of the text box and orientation of the text"),
            "billboard": _bool("Whether the text should always face the camera (true)"),
            "font_size": _num("Font size (height of one line of text)"),
            "scale_invariant": _bool("Whether `font_size` is in screen pixels (true)"),
            "color": _color("Color of the text"),
            "text": _str("Text"),
        },
    )


def _model() -> Schema:
    """``foxglove.ModelPrimitive``."""
    return _obj(
        "foxglove.ModelPrimitive",
        "A primitive representing a 3D model file loaded from an external URL or embedded data",
        {
            "pose": _pose("Origin of model relative to reference frame"),
            "scale": _vector3("Scale factor to apply to the model along each axis"),
            "color": _color("Solid color to use for the whole model if `override_color` is true"),
            "override_color": _bool("Whether to use the color specified in `color`"),
            "url": _str("URL pointing to model file"),
            "media_type": _str("3D model file format, e.g. model/gltf-binary"),
            "data": {
                "type": "string",
                "contentEncoding": "base64",
                "description": "Embedded model, base64",
            },
        },
    )


def _primitives() -> dict[str, Schema]:
    """The primitive arrays a ``foxglove.SceneEntity`` holds, by field name."""
    return {
        "arrows": _array(_arrow(), "Arrow primitives"),
        "cubes": _array(_cube(), "Cube primitives"),
        "spheres": _array(_sphere(), "Sphere primitives"),
        "cylinders": _array(_cylinder(), "Cylinder primitives"),
        "lines": _array(_line(), "Line primitives"),
        "triangles": _array(_triangles(), "Triangle list primitives"),
        "texts": _array(_text(), "Text primitives"),
        "models": _array(_model(), "Model primitives"),
    }


def scene_update_schema() -> Schema:
    """``foxglove.SceneUpdate``: entities (made of primitives) to add or replace, and deletions."""
    deletion = _obj(
        "foxglove.SceneEntityDeletion",
        "Command to remove previously published entities",
        {
            "timestamp": _time("Only matching entities earlier than this are deleted"),
            "type": _enum(
                "foxglove.SceneEntityDeletionType", "Type of deletion action", DELETION_TYPE
            ),
            "id": _str("Identifier which must match if `type` is `MATCHING_ID`"),
        },
    )
    key_value = _obj(
        "foxglove.KeyValuePair",
        "A key with its associated value",
        {"key": _str("Key"), "value": _str("Value")},
    )
    entity = _obj(
        "foxglove.SceneEntity",
        "A visual element in a 3D scene, made of primitives sharing one frame of reference",
        {
            "timestamp": _time("Timestamp of the entity"),
            "frame_id": _str("Frame of reference"),
            "id": _str("Identifier; replaces any prior entity on the same topic with this id"),
            "lifetime": _duration("Removed this long after `timestamp`; zero means never"),
            "frame_locked": _bool("Whether the entity follows `frame_id` as it moves (true)"),
            "metadata": _array(key_value, "Additional metadata; keys must be unique"),
            **_primitives(),
        },
    )
    return _obj(
        SCENE_UPDATE,
        "An update to the entities displayed in a 3D scene",
        {
            "deletions": _array(deletion, "Scene entities to delete"),
            "entities": _array(entity, "Scene entities to add or replace"),
        },
    )


def log_schema() -> Schema:
    """``foxglove.Log``: one log line with its time, level, message and source."""
    return _obj(
        LOG,
        "A log message",
        {
            "timestamp": _time("Timestamp of log message"),
            "level": _enum("foxglove.LogLevel", "Log level", LOG_LEVEL),
            "message": _str("Log message"),
            "name": _str("Process or node name"),
            "file": _str("Filename"),
            "line": {"type": "integer", "minimum": 0, "description": "Line number in the file"},
        },
    )


_BUILDERS = {
    FRAME_TRANSFORMS: frame_transforms_schema,
    SCENE_UPDATE: scene_update_schema,
    LOG: log_schema,
}


def _strictly(schema: Schema) -> Schema:
    schema = copy.deepcopy(schema)
    stack = [schema]
    while stack:
        node = stack.pop()
        if node.get("type") == "object" and "properties" in node:
            node["additionalProperties"] = False
            stack.extend(node["properties"].values())
        if "items" in node:
            stack.append(node["items"])
    return schema


def foxglove_schema(name: str, *, strict: bool = False) -> Schema:
    """The JSON Schema recorded for Foxglove schema ``name`` (KeyError if not one of ours)."""
    schema = _BUILDERS[name]()
    return _strictly(schema) if strict else schema
