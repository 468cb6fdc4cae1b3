"""DDS-Security (SROS2) with the PyPI ROS 2 wheels: not available, measured.

The Fast DDS of the wheels (``ros_fastrtps`` 2.14.5, ``rmw_fastrtps_cpp`` 8.4.3) is built without
``-DSECURITY=ON``, and no ``sros2`` package exists on PyPI. These tests pin down what happens, so
that the statement of docs/realtime-and-faults.md stays true, and tell us when it stops being true:

- the library lacks the DDS-Security builtin plugins (``builtin.PKI-DH``,
  ``builtin.Access-Permissions``, ``builtin.AES-GCM-GMAC``) and carries the code path of a build
  without security; rmw_fastrtps carries its "no security libraries" branch. **When a wheel with
  security appears, test_fast_dds_in_the_venv_lacks_the_security_plugins fails**: then revisit
  docs/realtime-and-faults.md and these tests;
- with a valid keystore (made here with openssl: CA, enclave identity, signed governance and
  permissions, the sros2 layout) and ``ROS_SECURITY_ENABLE=true``, ``rclpy.init()`` finds the
  enclave but creating any node fails, in ``Enforce`` and in ``Permissive`` mode alike, with
  rmw_fastrtps's "This Fast DDS version doesn't have the security libraries" error;
- an ``Enforce`` enclave that does not exist fails earlier, in ``rclpy.init()``;
- what does run is unauthenticated: a ``Permissive`` node whose enclave is missing runs without
  security, and the DDS-Security properties given to Fast DDS directly (an XML profile with
  ``dds.sec.*``, the route that bypasses rmw) are silently ignored: that participant exchanges
  data with a plain one, which a secured participant (governance: no unauthenticated
  participants) would refuse. A control run shows the XML profile itself is applied.

Every process runs on a private random domain with discovery on loopback (``ros_env``).
"""

from __future__ import annotations

import ast
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from ros_helpers import ros_env

VENV_LIB = Path(sys.prefix) / "lib"
ENCLAVE = "/x"

NO_SECURITY_LIBRARIES = (
    "This Fast DDS version doesn't have the security libraries\n"
    "Please compile Fast DDS using the -DSECURITY=ON CMake option"
)

# A node in a child process: rclpy.init, create_node, then (talk/listen) a bounded exchange on
# /sec_test. Prints one "RESULT ..." line per stage; exit codes 3 (init failed), 4 (node failed).
CHILD = r"""
import sys, time
import rclpy
from std_msgs.msg import String

role = sys.argv[1]
try:
    rclpy.init(args=sys.argv)
except Exception as err:
    print("RESULT init-failed", type(err).__name__, repr(str(err)), flush=True)
    sys.exit(3)
print("RESULT init-ok", flush=True)
try:
    node = rclpy.create_node("sec_" + role)
except Exception as err:
    print("RESULT node-failed", type(err).__name__, repr(str(err)), flush=True)
    sys.exit(4)
print("RESULT node-ok", flush=True)
got = []
if role == "talk":
    pub = node.create_publisher(String, "/sec_test", 10)
elif role == "listen":
    node.create_subscription(String, "/sec_test", lambda m: got.append(m.data), 10)
start = time.monotonic()
matched_at = None
for _ in range(400):  # at most ~6 s
    if time.monotonic() - start > 6.0:
        break
    if role == "talk":
        pub.publish(String(data="hello"))
        if matched_at is None and pub.get_subscription_count() > 0:
            matched_at = time.monotonic()
        if matched_at is not None and time.monotonic() - matched_at > 1.5:
            break
    elif role == "listen" and len(got) >= 10:
        break
    rclpy.spin_once(node, timeout_sec=0.02)
print("RESULT received", len(got), flush=True)
node.destroy_node()
rclpy.shutdown()
"""


# -- the keystore --------------------------------------------------------------------------------
GOVERNANCE = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_governance.xsd">
  <domain_access_rules>
    <domain_rule>
      <domains><id_range><min>0</min><max>232</max></id_range></domains>
      <allow_unauthenticated_participants>false</allow_unauthenticated_participants>
      <enable_join_access_control>true</enable_join_access_control>
      <discovery_protection_kind>ENCRYPT</discovery_protection_kind>
      <liveliness_protection_kind>ENCRYPT</liveliness_protection_kind>
      <rtps_protection_kind>SIGN</rtps_protection_kind>
      <topic_access_rules>
        <topic_rule>
          <topic_expression>*</topic_expression>
          <enable_discovery_protection>true</enable_discovery_protection>
          <enable_liveliness_protection>true</enable_liveliness_protection>
          <enable_read_access_control>true</enable_read_access_control>
          <enable_write_access_control>true</enable_write_access_control>
          <metadata_protection_kind>ENCRYPT</metadata_protection_kind>
          <data_protection_kind>ENCRYPT</data_protection_kind>
        </topic_rule>
      </topic_access_rules>
    </domain_rule>
  </domain_access_rules>
</dds>
"""

PERMISSIONS = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance"
     xsi:noNamespaceSchemaLocation="http://www.omg.org/spec/DDS-SECURITY/20170901/omg_shared_ca_permissions.xsd">
  <permissions>
    <grant name="{enclave}">
      <subject_name>CN={enclave}</subject_name>
      <validity>
        <not_before>2020-01-01T00:00:00</not_before>
        <not_after>2100-01-01T00:00:00</not_after>
      </validity>
      <allow_rule>
        <domains><id_range><min>0</min><max>232</max></id_range></domains>
        <publish><topics><topic>*</topic></topics></publish>
        <subscribe><topics><topic>*</topic></topics></subscribe>
      </allow_rule>
      <default>DENY</default>
    </grant>
  </permissions>
</dds>
"""


def _openssl(*args: str, cwd: Path) -> None:
    out = subprocess.run(["openssl", *args], cwd=cwd, capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, f"openssl {' '.join(args)}: {out.stderr}"


@pytest.fixture(scope="module")
def keystore(tmp_path_factory) -> Path:
    """A minimal valid sros2-layout keystore: one CA (identity and permissions), enclave /x with
    its ECDSA P-256 identity (CN=/x) and CA-signed (S/MIME) governance and permissions."""
    if shutil.which("openssl") is None:
        pytest.skip("openssl is not installed")
    root = tmp_path_factory.mktemp("keystore")
    enclave = root / "enclaves" / ENCLAVE.strip("/")
    enclave.mkdir(parents=True)
    _openssl("ecparam", "-name", "prime256v1", "-genkey", "-noout", "-out", "ca.key.pem", cwd=root)
    _openssl(
        "req", "-x509", "-new", "-key", "ca.key.pem", "-out", "ca.cert.pem", "-days", "2",
        "-sha256", "-subj", "/CN=tail_buffet_test_ca", cwd=root,
    )  # fmt: skip
    _openssl("ecparam", "-name", "prime256v1", "-genkey", "-noout", "-out", "key.pem", cwd=enclave)
    subject = "/CN=" + ENCLAVE.replace("/", "\\/")  # CN=/x, the enclave name as sros2 writes it
    _openssl("req", "-new", "-key", "key.pem", "-out", "req.csr", "-subj", subject, cwd=enclave)
    _openssl(
        "x509", "-req", "-in", "req.csr", "-CA", "../../ca.cert.pem", "-CAkey", "../../ca.key.pem",
        "-CAcreateserial", "-out", "cert.pem", "-days", "2", "-sha256", cwd=enclave,
    )  # fmt: skip
    (enclave / "req.csr").unlink()
    for name in ("identity_ca.cert.pem", "permissions_ca.cert.pem"):
        shutil.copy(root / "ca.cert.pem", enclave / name)
    (enclave / "governance.xml").write_text(GOVERNANCE)
    (enclave / "permissions.xml").write_text(PERMISSIONS.format(enclave=ENCLAVE))
    for doc in ("governance", "permissions"):
        _openssl(
            "smime", "-sign", "-text", "-in", f"{doc}.xml", "-out", f"{doc}.p7s",
            "-signer", "../../ca.cert.pem", "-inkey", "../../ca.key.pem", cwd=enclave,
        )  # fmt: skip
        _openssl("smime", "-verify", "-in", f"{doc}.p7s", "-CAfile", "permissions_ca.cert.pem",
                 "-out", "/dev/null", cwd=enclave)  # fmt: skip
    _openssl("verify", "-CAfile", "identity_ca.cert.pem", "cert.pem", cwd=enclave)
    return root


# -- helpers -------------------------------------------------------------------------------------
def _child_script(tmp_path: Path) -> Path:
    path = tmp_path / "sec_child.py"
    path.write_text(CHILD)
    return path


def _run(script: Path, role: str, env: dict, *ros_args: str) -> subprocess.CompletedProcess:
    args = [sys.executable, str(script), role, *(("--ros-args", *ros_args) if ros_args else ())]
    return subprocess.run(args, env=env, capture_output=True, text=True, timeout=60)


def _results(out: str) -> list[str]:
    return [line[len("RESULT ") :] for line in out.splitlines() if line.startswith("RESULT ")]


def _received(out: str) -> int:
    found = [int(m) for m in re.findall(r"^RESULT received (\d+)$", out, re.M)]
    assert len(found) == 1, out
    return found[0]


def _talk_and_listen(script: Path, talker_env: dict, listener_env: dict) -> tuple[str, str]:
    """A talker and a listener at once (each bounded to ~6 s); their stdout."""
    procs = [
        subprocess.Popen(
            [sys.executable, str(script), role],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for role, env in (("talk", talker_env), ("listen", listener_env))
    ]
    outs = []
    try:
        for p in procs:
            outs.append(p.communicate(timeout=60)[0])
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    return outs[0], outs[1]


def _secure_env(keystore: Path, strategy: str) -> dict:
    env = ros_env()
    env.update(
        ROS_SECURITY_KEYSTORE=str(keystore),
        ROS_SECURITY_ENABLE="true",
        ROS_SECURITY_STRATEGY=strategy,
    )
    env.pop("ROS_SECURITY_ENCLAVE_OVERRIDE", None)
    return env


# -- the tests -----------------------------------------------------------------------------------
def test_fast_dds_in_the_venv_lacks_the_security_plugins():
    """The installed Fast DDS has no DDS-Security plugins and was built without SECURITY; the
    installed rmw_fastrtps was built against it (its no-security branch). Fails, deliberately,
    once a wheel with security is installed."""
    fastdds = sorted(VENV_LIB.glob("libfastrtps.so.*.*.*"))
    assert fastdds, f"no libfastrtps.so.X.Y.Z in {VENV_LIB}"
    data = fastdds[-1].read_bytes()
    for plugin in (b"builtin.PKI-DH", b"builtin.Access-Permissions", b"builtin.AES-GCM-GMAC"):
        assert plugin not in data, f"{fastdds[-1].name} now has {plugin!r}: security available?"
    assert b"Received PID_IDENTITY_TOKEN but security is disabled" in data
    rmw = (VENV_LIB / "librmw_fastrtps_shared_cpp.so").read_bytes()
    assert NO_SECURITY_LIBRARIES.encode() in rmw


@pytest.mark.parametrize("strategy", ["Enforce", "Permissive"])
def test_a_node_with_a_valid_keystore_cannot_be_created(tmp_path, keystore, strategy):
    """ROS_SECURITY_ENABLE=true, a valid keystore, ``--enclave /x``: rcl finds the enclave and
    ``rclpy.init()`` succeeds, then ``create_node`` raises RCLError "error creating node: This
    Fast DDS version doesn't have the security libraries / Please compile Fast DDS using the
    -DSECURITY=ON CMake option" (rmw_fastrtps refuses any security root path in a build without
    security, whatever the strategy). No secured node can exist with these wheels."""
    out = _run(
        _child_script(tmp_path), "none", _secure_env(keystore, strategy), "--enclave", ENCLAVE
    )
    assert out.returncode == 4, out.stdout + out.stderr
    results = _results(out.stdout)
    assert results[0] == "init-ok" and results[1].startswith("node-failed RCLError ")
    assert f"error creating node: {NO_SECURITY_LIBRARIES}" in ast.literal_eval(
        results[1].split(" ", 2)[2]
    )
    assert f"Found security directory: {keystore}/enclaves/x" in out.stderr


def test_an_enforced_missing_enclave_fails_in_init(tmp_path, keystore):
    """Enforce with an enclave the keystore lacks: rclpy.init() itself fails (rcl's check)."""
    out = _run(
        _child_script(tmp_path), "none", _secure_env(keystore, "Enforce"), "--enclave", "/y"
    )
    assert out.returncode == 3, out.stdout + out.stderr
    (result,) = _results(out.stdout)
    expected = f"SECURITY ERROR: directory '{keystore}/enclaves/y' does not exist."
    assert result.startswith("init-failed RCLError ") and expected in result


def test_what_runs_is_unauthenticated(tmp_path, keystore):
    """The two ways a participant with "security" settings does run, and that neither is
    secured: each exchanges data with a plain participant (no keystore, no properties).

    1. Permissive with a missing enclave: rcl silently drops security; the node talks.
    2. Fast DDS configured directly (FASTRTPS_DEFAULT_PROFILES_FILE, the participant's
       ``dds.sec.auth/access/crypto`` properties pointing at the valid keystore): the
       properties are ignored; the plain listener receives. Control: the same mechanism with a
       profile allowing one participant only (``total_participants`` max 1) does cut the
       exchange, so the profile file is really applied.
    """
    script = _child_script(tmp_path)
    plain = ros_env()
    permissive = _secure_env(keystore, "Permissive")
    permissive.update(ROS_DOMAIN_ID=plain["ROS_DOMAIN_ID"], ROS_SECURITY_ENCLAVE_OVERRIDE="/y")
    talk, listen = _talk_and_listen(script, permissive, plain)
    assert _results(talk)[:2] == ["init-ok", "node-ok"], talk
    assert _received(listen) > 0, listen

    enclave = keystore / "enclaves" / "x"
    props = {
        "dds.sec.auth.plugin": "builtin.PKI-DH",
        "dds.sec.auth.builtin.PKI-DH.identity_ca": f"file://{enclave}/identity_ca.cert.pem",
        "dds.sec.auth.builtin.PKI-DH.identity_certificate": f"file://{enclave}/cert.pem",
        "dds.sec.auth.builtin.PKI-DH.private_key": f"file://{enclave}/key.pem",
        "dds.sec.access.plugin": "builtin.Access-Permissions",
        "dds.sec.access.builtin.Access-Permissions.permissions_ca": (
            f"file://{enclave}/permissions_ca.cert.pem"
        ),
        "dds.sec.access.builtin.Access-Permissions.governance": f"file://{enclave}/governance.p7s",
        "dds.sec.access.builtin.Access-Permissions.permissions": (
            f"file://{enclave}/permissions.p7s"
        ),
        "dds.sec.crypto.plugin": "builtin.AES-GCM-GMAC",
    }
    entries = "".join(
        f"<property><name>{k}</name><value>{v}</value></property>" for k, v in props.items()
    )
    secured = _profile(tmp_path / "secured.xml", f"<propertiesPolicy><properties>{entries}"
                       "</properties></propertiesPolicy>")  # fmt: skip
    alone = _profile(
        tmp_path / "alone.xml",
        "<allocation><total_participants><initial>1</initial><maximum>1</maximum>"
        "<increment>0</increment></total_participants></allocation>",
    )
    for profile, expect_data in ((alone, False), (secured, True)):
        plain = ros_env()
        talker = dict(plain, FASTRTPS_DEFAULT_PROFILES_FILE=str(profile))
        talk, listen = _talk_and_listen(script, talker, plain)
        assert _results(talk)[:2] == ["init-ok", "node-ok"], talk
        assert (_received(listen) > 0) == expect_data, (profile.name, listen)


def _profile(path: Path, rtps: str) -> Path:
    path.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">'
        f'<participant profile_name="test" is_default_profile="true"><rtps>{rtps}</rtps>'
        "</participant></profiles>\n"
    )
    return path
