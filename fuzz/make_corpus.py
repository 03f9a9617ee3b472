"""Write the seed corpora of the fuzz targets (fuzz/corpus/<target>/).

``python fuzz/make_corpus.py`` rewrites them deterministically: the paper
scenario, variants of it (every enum value, the rig keys, given estimates,
typical mistakes: truncation, a missing key, wrong types, NaN, duplicate and
dotted names, bad escapes, lone surrogates, a tiny dt), valid escapes and CRLF,
and one valid packet of every type plus a few near misses. The files are
committed; the fuzz runs add their findings to a scratch copy, never here.
"""

from __future__ import annotations

import json
import re
import struct
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CORPUS = ROOT / "fuzz" / "corpus"


def layout_hash32() -> int:
    """``HELI_LAYOUT_HASH32`` of ``generated/heli_layout.h``.

    Returns
    -------
    int
        The 32-bit layout hash every packet carries.
    """
    text = (ROOT / "generated" / "heli_layout.h").read_text()
    m = re.search(r"#define HELI_LAYOUT_HASH32 (0x[0-9a-fA-F]+)u", text)
    if m is None:
        raise RuntimeError("HELI_LAYOUT_HASH32 not found in generated/heli_layout.h")
    return int(m.group(1), 16)


def packet(ptype: int, seq: int, payload: bytes, layout: int | None = None, magic: int = 0x494C4548,
           version: int = 1) -> bytes:
    """One 32-byte packet in the format of ``harness/include/heli_io.h``.

    Parameters
    ----------
    ptype : int
        ``HELI_PKT_*`` type.
    seq : int
        Sequence number.
    payload : bytes
        Up to 16 bytes (zero padded).
    layout : int, optional
        Layout hash (default: the generated one).
    magic, version : int
        Header fields (for near misses).

    Returns
    -------
    bytes
        The packet.
    """
    lay = layout_hash32() if layout is None else layout
    return struct.pack("<IHHII", magic, version, ptype, seq, lay) + payload.ljust(16, b"\0")


def scenario_seeds() -> dict[str, bytes]:
    """Scenario texts: valid variants and typical bad files.

    Returns
    -------
    dict of str to bytes
        File name to content.
    """
    paper_text = (ROOT / "scenarios" / "paper.json").read_text()
    paper = json.loads(paper_text)
    out: dict[str, bytes] = {"paper.json": paper_text.encode()}

    def variant(name: str, **edits: object) -> None:
        sc = json.loads(paper_text)
        for dotted, value in edits.items():
            node = sc
            keys = dotted.split("__")
            for k in keys[:-1]:
                node = node.setdefault(k, {})
            node[keys[-1]] = value
        out[name] = json.dumps(sc, indent=1).encode()

    variant("rig_ts05.json", timing__ts=0.5, rig={"run_time_s": 5.0, "backend": "udp", "udp_port": 47555,
                                                   "theta_limit_deg": 40.0, "rate_limit_deg_s": 300.0,
                                                   "lock_memory": False, "realtime": False})
    variant("psi_inverse.json", timing__psi_kind="inverse")
    variant("psi_power.json", timing__psi_kind="power", timing__psi_m=2.0)
    variant("table_printed.json", plant__parameter_set="seed-table", plant__yaw_inertia="lagrangian")
    variant("given_estimates.json", estimates={"phi0": "given", "phi1": [0.1, 0.2, 0.3], "phi2": [0.4, 0.5],
                                               "rho0": "given", "rho": [0.1, 0.05]})
    variant("tanh_volts.json", input_path="tanh_volts", sim__mode="sampled")
    variant("u_volts.json", input_path="u_volts", sim__decimate=1)
    variant("bad_ts_ge_tp.json", timing__ts=10.0)
    variant("bad_xi_not_spd.json", gains__xi1=[[1, 2, 0], [2, 1, 0], [0, 0, 1]])
    variant("bad_type.json", gains__gamma1="7")
    variant("bad_unknown_key.json", gains__gamma9=1.0)
    out["bad_truncated.json"] = paper_text[: len(paper_text) // 2].encode()
    out["bad_nan.json"] = paper_text.replace('"gamma1": 7.0', '"gamma1": NaN').encode()
    out["bad_huge.json"] = paper_text.replace('"gamma1": 7.0', '"gamma1": 1e999').encode()
    out["bad_dup_key.json"] = paper_text.replace('"gamma1": 7.0', '"gamma1": 7.0, "gamma1": 8.0').encode()
    out["bad_dotted_key.json"] = paper_text.replace('"timing"', '"timing.ts": 0.5, "timing"').encode()
    out["bad_u_escape.json"] = paper_text.replace('"ts": 9.9', '"ts": 9.9, "ts\\u00zz": 0.5').encode()
    out["bad_lone_surrogate.json"] = paper_text.replace('"paper:', '"\\ud800paper:').encode()
    out["bad_nul_escape.json"] = paper_text.replace('"tp_over"', '"tp_over\\u0000"').encode()
    out["bad_trailing_comma.json"] = paper_text.replace('"rho0": "nominal"}', '"rho0": "nominal",}').encode()
    out["bad_tiny_dt.json"] = paper_text.replace('"dt": 0.0001', '"dt": 3e-18').encode()
    out["bad_long_integer.json"] = paper_text.replace('"gamma1": 7.0', '"gamma1": ' + "1" * 5000).encode()
    out["escapes_crlf.json"] = (paper_text.replace('"paper:', '"\\u0070\\ud83d\\ude81 \\"p\\" \u00e9:')
                                .replace('"tp"', '"\\u0074p"').replace("\n", "\r\n").encode())
    missing = dict(paper)
    del missing["timing"]
    out["bad_missing.json"] = json.dumps(missing).encode()
    out["bad_deep.json"] = b"[" * 2000 + b"]" * 2000
    out["bad_utf8.json"] = paper_text.replace("paper:", "paper \xff\xfe:").encode("latin-1")
    return out


def packet_seeds() -> dict[str, bytes]:
    """Packets: one valid packet per type and a few near misses.

    Returns
    -------
    dict of str to bytes
        File name to content.
    """
    return {
        "hello.bin": packet(1, 0, struct.pack("<dII", 1e-3, 10, 0)),
        "sample.bin": packet(2, 7, struct.pack("<q", 1234)),
        "volts.bin": packet(3, 8, struct.pack("<dd", 2.5, -1.25)),
        "bye.bin": packet(4, 9, b""),
        "counts.bin": packet(5, 7, struct.pack("<iiq", -455, 273, 1234)),
        "bad_magic.bin": packet(5, 1, b"", magic=0x494C4549),
        "bad_version.bin": packet(5, 1, b"", version=2),
        "bad_layout.bin": packet(5, 1, b"", layout=0),
        "bad_type.bin": packet(6, 1, b""),
        "bad_volts_nan.bin": packet(3, 1, struct.pack("<dd", float("nan"), 0.0)),
        "short.bin": packet(2, 1, struct.pack("<q", 1))[:31],
    }


def main() -> int:
    """Write both corpora.

    Returns
    -------
    int
        Exit status.
    """
    for target, seeds in (("scenario", scenario_seeds()), ("packet", packet_seeds())):
        d = CORPUS / target
        d.mkdir(parents=True, exist_ok=True)
        for name, data in seeds.items():
            (d / name).write_bytes(data)
        print(f"{d}: {len(seeds)} files")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
