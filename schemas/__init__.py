"""Messages and key expressions of the sonarnav bus (no transport code here)."""

from .codec import DecodeError, decode, encode

__all__ = ["DecodeError", "decode", "encode"]
