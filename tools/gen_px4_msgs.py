#!/usr/bin/env python3
"""Generate crates/px4dds/src/px4_msgs.rs from PX4's px4_msgs `.msg` files.

    tools/gen_px4_msgs.py --git-dir PATH/px4_msgs.git > crates/px4dds/src/px4_msgs.rs
    cargo fmt -p px4dds

PATH is a clone of https://github.com/PX4/px4_msgs with the branches release/1.15 ..
release/1.18 (local branches or origin/ remotes). The output is committed, so neither CI
nor a build needs the clone; PX4's files themselves are not committed.

For every release and message the output holds:
- a serde struct with the fields in `.msg` order (CDR serializes in that order, aligning
  each primitive to its own size, at most 8: PX4's Tools/msg/templates/ucdr/msg.h.em),
  and the message's constants as associated consts;
- the MESSAGE_VERSION (0 when the file has none: PX4's uxrce_dds_client does the same),
- the CDR payload size computed with PX4's padding rule (without the 4-byte header),
- the field lines PX4 hashes for message_format_response and their 32-bit FNV-1a hash
  (PX4's Tools/msg/px_generate_uorb_topic_helper.py, get_message_hash: for each field in
  file order, "<type> <name>\n", type as written, e.g. "float32[12]"; constants and
  comments are not part of it).
A release whose fields and constants equal an earlier release's re-exports that struct.
"""

import argparse
import re
import subprocess
import sys

RELEASES = ["1.15", "1.16", "1.17", "1.18"]
MESSAGES = [
    "ActuatorMotors",
    "OffboardControlMode",
    "VehicleCommand",
    "VehicleCommandAck",
    "VehicleStatus",
    "VehicleControlMode",
    "VehicleOdometry",
    "VehicleAttitude",
    "SensorCombined",
    "VehicleAngularVelocity",
    "VehicleAcceleration",
    "FailsafeFlags",
    "FailureDetectorStatus",
    "MessageFormatRequest",
    "MessageFormatResponse",
]

# .msg primitive -> (Rust type, size in bytes)
PRIMITIVES = {
    "bool": ("bool", 1),
    "char": ("u8", 1),
    "byte": ("u8", 1),
    "int8": ("i8", 1),
    "uint8": ("u8", 1),
    "int16": ("i16", 2),
    "uint16": ("u16", 2),
    "int32": ("i32", 4),
    "uint32": ("u32", 4),
    "int64": ("i64", 8),
    "uint64": ("u64", 8),
    "float32": ("f32", 4),
    "float64": ("f64", 8),
}
RUST_KEYWORDS = {"type", "match", "ref", "mod", "move", "loop", "use", "where", "box", "in"}
FIELD_RE = re.compile(r"^([A-Za-z0-9_/]+)(\[(\d+)\])?\s+([a-z][a-z0-9_]*)$")
CONST_RE = re.compile(r"^([A-Za-z0-9_]+)\s+([A-Z][A-Z0-9_]*)\s*=\s*(\S+)$")


def git_show(git_dir, release, path):
    for ref in (f"origin/release/{release}", f"release/{release}"):
        r = subprocess.run(["git", "--git-dir", git_dir, "show", f"{ref}:{path}"],
                           capture_output=True, text=True)
        if r.returncode == 0:
            return r.stdout
    sys.exit(f"gen_px4_msgs: {path} not found on release/{release} in {git_dir}")


def parse(text, where):
    """Fields [(type_text, base, array_len, name)] and constants [(type, NAME, value)]."""
    fields, consts = [], []
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        c = CONST_RE.match(line)
        if c:
            consts.append((c.group(1), c.group(2), c.group(3)))
            continue
        f = FIELD_RE.match(line)
        if not f:
            sys.exit(f"gen_px4_msgs: {where}: cannot parse line {raw!r}")
        base, n, name = f.group(1), f.group(3), f.group(4)
        if base not in PRIMITIVES:
            sys.exit(f"gen_px4_msgs: {where}: field {name}: nested type {base} is not supported")
        type_text = base + (f"[{n}]" if n else "")
        fields.append((type_text, base, int(n) if n else None, name))
    return fields, consts


def cdr_size(fields):
    """PX4's ucdr layout: each field aligned to its element size; no trailing padding."""
    offset = 0
    for _, base, n, _ in fields:
        size = PRIMITIVES[base][1]
        offset += (size - offset % size) % size
        offset += size * (n or 1)
    return offset


def fnv1a32(text):
    h = 0x811C9DC5
    for ch in text:
        h ^= ord(ch)
        h = (h * 0x01000193) & 0xFFFFFFFF
    return h


def hash_text(fields):
    return "".join(f"{t} {name}\n" for t, _, _, name in fields)


def rust_field(name):
    return f"r#{name}" if name in RUST_KEYWORDS else name


def rust_type(base, n):
    t = PRIMITIVES[base][0]
    return f"[{t}; {n}]" if n else t


def rust_default(base, n):
    t = PRIMITIVES[base][0]
    zero = "false" if t == "bool" else ("0.0" if t.startswith("f") else "0")
    return f"[{zero}; {n}]" if n else zero


def rust_const(ctype, value):
    if ctype not in PRIMITIVES:
        return None
    t = PRIMITIVES[ctype][0]
    if t == "bool":
        v = value.lower()
        return t, v if v in ("true", "false") else None
    if t.startswith("f"):
        try:
            float(value)
        except ValueError:
            return None
        return t, value if ("." in value or "e" in value.lower()) else value + ".0"
    try:
        int(value, 0)
    except ValueError:
        return None
    return t, value


def snake(name):
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def emit_struct(out, msg, fields, consts):
    # serde and Default derive arrays of up to 32 elements; longer ones (char[50]) need
    # serde_big_array and a written-out Default.
    big = any(n is not None and n > 32 for _, _, n, _ in fields)
    derives = "Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize"
    out.append(f"    #[derive({derives}{'' if big else ', Default'})]")
    out.append(f"    pub struct {msg} {{")
    for t, base, n, name in fields:
        if n is not None and n > 32:
            out.append('        #[serde(with = "serde_big_array::BigArray")]')
        out.append(f"        pub {rust_field(name)}: {rust_type(base, n)}, // {t}")
    out.append("    }")
    if big:
        out.append("")
        out.append(f"    impl Default for {msg} {{")
        out.append("        fn default() -> Self {")
        out.append("            Self {")
        for _, base, n, name in fields:
            out.append(f"                {rust_field(name)}: {rust_default(base, n)},")
        out.append("            }")
        out.append("        }")
        out.append("    }")
    usable = [(name, rust_const(ct, v)) for ct, name, v in consts if name != "MESSAGE_VERSION"]
    usable = [(name, c) for name, c in usable if c and c[1] is not None]
    if usable:
        out.append("")
        out.append(f"    impl {msg} {{")
        for name, (t, v) in usable:
            out.append(f"        pub const {name}: {t} = {v};")
        out.append("    }")
    out.append("")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--git-dir", required=True, help="a px4_msgs clone's git directory")
    args = ap.parse_args()

    parsed = {}  # (release, msg) -> (fields, consts, version)
    for rel in RELEASES:
        for msg in MESSAGES:
            text = git_show(args.git_dir, rel, f"msg/{msg}.msg")
            fields, consts = parse(text, f"release/{rel} {msg}.msg")
            version = 0
            for _, name, v in consts:
                if name == "MESSAGE_VERSION":
                    version = int(v, 0)
            parsed[(rel, msg)] = (fields, [c for c in consts if c[1] != "MESSAGE_VERSION"], version)

    out = [
        "// @generated by tools/gen_px4_msgs.py from PX4/px4_msgs release/1.15 .. release/1.18.",
        "// Do not edit by hand: change the generator and run it again.",
        "//! px4_msgs types per PX4 release, with the facts the DDS face needs about each message.",
        "",
        "use crate::{MessageInfo, Release};",
        "",
    ]
    defined = {}  # msg -> list of (release, fields, consts)
    for rel in RELEASES:
        mod = "v" + rel.replace(".", "_")
        out.append(f"/// The px4_msgs of PX4 v{rel} (branch release/{rel}).")
        out.append(f"pub mod {mod} {{")
        for msg in MESSAGES:
            fields, consts, _ = parsed[(rel, msg)]
            same = [r for r, f, c in defined.get(msg, []) if f == fields and c == consts]
            if same:
                src = "v" + same[0].replace(".", "_")
                out.append(f"    pub use super::{src}::{msg};")
                out.append("")
            else:
                out.append(f"    /// `{msg}.msg` of release/{rel}.")
                emit_struct(out, msg, fields, consts)
                defined.setdefault(msg, []).append((rel, fields, consts))
        out.append("}")
        out.append("")

    out.append("/// Every generated message of `release`, in a fixed order.")
    out.append("pub fn messages(release: Release) -> &'static [MessageInfo] {")
    out.append("    match release {")
    for rel in RELEASES:
        out.append(f"        Release::V{rel.replace('.', '_')} => &[")
        for msg in MESSAGES:
            fields, _, version = parsed[(rel, msg)]
            text = hash_text(fields)
            out.append("            MessageInfo {")
            out.append(f"                name: \"{msg}\",")
            out.append(f"                uorb_name: \"{snake(msg)}\",")
            out.append(f"                message_version: {version},")
            out.append(f"                cdr_size: {cdr_size(fields)},")
            out.append(f"                hash: 0x{fnv1a32(text):08x},")
            out.append(f"                hashed_fields: {rust_str(text)},")
            out.append("            },")
        out.append("        ],")
    out.append("    }")
    out.append("}")
    sys.stdout.write("\n".join(out) + "\n")


def rust_str(text):
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'


if __name__ == "__main__":
    main()
