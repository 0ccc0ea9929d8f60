"""Hypothesis strategies that damage valid files the way storage, transfers and attackers do."""

from __future__ import annotations

from hypothesis import strategies as st

# one edit: overwrite, insert, delete, truncate, duplicate a chunk, or flip one bit
_EDITS = ("overwrite", "insert", "delete", "truncate", "duplicate", "flip")


@st.composite
def mutated_bytes(draw: st.DrawFn, base: bytes, hot: int | None = None, max_edits: int = 6) -> bytes:
    """``base`` with 1 to ``max_edits`` edits; with ``hot``, most land in the first ``hot`` bytes.

    ``hot`` points the fuzzer at headers, where one changed byte changes what
    the whole rest of the file means.
    """
    data = bytearray(base)
    for _ in range(draw(st.integers(1, max_edits))):
        if not data:
            break
        edit = draw(st.sampled_from(_EDITS))
        limit = len(data) if hot is None or draw(st.booleans()) and draw(st.booleans()) else min(hot, len(data))
        position = draw(st.integers(0, max(limit - 1, 0)))
        if edit == "overwrite":
            chunk = draw(st.binary(min_size=1, max_size=8))
            data[position : position + len(chunk)] = chunk
        elif edit == "insert":
            data[position:position] = draw(st.binary(min_size=1, max_size=64))
        elif edit == "delete":
            del data[position : position + draw(st.integers(1, 64))]
        elif edit == "truncate":
            del data[draw(st.integers(0, len(data) - 1)) :]
        elif edit == "duplicate":
            size = draw(st.integers(1, 256))
            data[position:position] = data[position : position + size]
        else:
            data[position] ^= 1 << draw(st.integers(0, 7))
    return bytes(data)


#: Text that numeric cells, labels and names are replaced with.
odd_text = st.one_of(
    st.sampled_from(["", "nan", "NaN", "inf", "-inf", "1e999", "0x10", "1,2", " ", "\t", "\"", "1e-400", "-0", "١٢"]),
    st.text(max_size=12),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**30), 10**30).map(str),
)
