"""Certificates a test makes for itself with openssl: a CA and certificates it signs."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path


def openssl(*argv: str, cwd: Path) -> None:
    subprocess.run(["openssl", *argv], cwd=cwd, check=True, capture_output=True)


def available() -> bool:
    return shutil.which("openssl") is not None


def make_ca(folder: Path) -> Path:
    """ca.pem and ca-key.pem in `folder` (valid two days)."""
    openssl(
        *("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2"),
        *("-subj", "/CN=swarm test CA", "-keyout", "ca-key.pem", "-out", "ca.pem"),
        cwd=folder,
    )
    return folder / "ca.pem"


def make_cert(folder: Path, name: str, common_name: str, ips: list[str]) -> tuple[Path, Path]:
    """NAME.pem and NAME-key.pem, signed by the CA in `folder`, for `common_name` and `ips`."""
    openssl(
        *("req", "-newkey", "rsa:2048", "-nodes", "-subj", f"/CN={common_name}"),
        *("-keyout", f"{name}-key.pem", "-out", f"{name}.csr"),
        cwd=folder,
    )
    san = ",".join([*(f"IP:{ip}" for ip in ips), "DNS:localhost"])
    (folder / f"{name}.ext").write_text(f"subjectAltName={san}\n")
    openssl(
        *("x509", "-req", "-in", f"{name}.csr", "-CA", "ca.pem", "-CAkey", "ca-key.pem"),
        *("-CAcreateserial", "-days", "2", "-extfile", f"{name}.ext", "-out", f"{name}.pem"),
        cwd=folder,
    )
    return folder / f"{name}.pem", folder / f"{name}-key.pem"
