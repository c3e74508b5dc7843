"""`sonarnav deploy certs DIR`: a certificate authority and the boat's and shore's
certificates for the mutual-TLS link, made with the openssl command (OpenSSL 3)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path


class CertError(RuntimeError):
    pass


def _openssl(*args: str, cwd: Path) -> None:
    exe = shutil.which("openssl")
    if exe is None:
        raise CertError("the openssl command is needed (Debian: apt-get install openssl)")
    proc = subprocess.run([exe, *args], cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise CertError(f"openssl {' '.join(args[:2])} failed: {proc.stderr.strip()}")


def make_certs(out: str | Path, names: dict[str, list[str]], days: int = 825) -> dict[str, Path]:
    """`names`: certificate common name -> its subject alternative names ("DNS:boat",
    "IP:10.0.0.1"). Writes ca.pem, ca.key and NAME.pem, NAME.key for each; the common
    names are what the boat router's access control matches (`cert_common_names`)."""
    d = Path(out)
    d.mkdir(parents=True, exist_ok=True)
    if not (d / "ca.pem").exists():
        _openssl("req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes",
                 "-keyout", "ca.key", "-out", "ca.pem", "-days", str(days), "-subj", "/CN=sonarnav-ca",
                 "-addext", "basicConstraints=critical,CA:TRUE", "-addext", "keyUsage=critical,keyCertSign,cRLSign",
                 cwd=d)
    written = {"ca": d / "ca.pem"}
    for cn, sans in names.items():
        _openssl("req", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256", "-nodes", "-keyout", f"{cn}.key",
                 "-out", f"{cn}.csr", "-subj", f"/CN={cn}", cwd=d)
        ext = d / f"{cn}.ext"
        ext.write_text("basicConstraints=CA:FALSE\nkeyUsage=digitalSignature,keyEncipherment\n"
                       "extendedKeyUsage=serverAuth,clientAuth\n"
                       f"subjectAltName={','.join(sans or [f'DNS:{cn}'])}\n")
        _openssl("x509", "-req", "-in", f"{cn}.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
                 "-out", f"{cn}.pem", "-days", str(days), "-extfile", ext.name, cwd=d)
        (d / f"{cn}.csr").unlink()
        ext.unlink()
        (d / f"{cn}.key").chmod(0o600)
        written[cn] = d / f"{cn}.pem"
    (d / "ca.key").chmod(0o600)
    return written
