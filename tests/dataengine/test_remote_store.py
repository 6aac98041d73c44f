"""Builds into an object store: a real S3 protocol server (moto, on 127.0.0.1) through s3fs."""

import importlib.util
import json

import pytest

if not all(importlib.util.find_spec(m) for m in ("s3fs", "moto", "boto3")):
    pytest.skip("remote-store tests need the 'remote' extra (s3fs) and moto", allow_module_level=True)

from dataengine import open_dataset  # noqa: E402
from dataengine.build import build  # noqa: E402
from dataengine.recipe import parse_recipe  # noqa: E402
from dataengine.verify import verify_dataset  # noqa: E402
from tests.conftest import tiny_recipe  # noqa: E402


@pytest.fixture(scope="module")
def s3():
    import boto3
    import s3fs
    from moto.server import ThreadedMotoServer

    server = ThreadedMotoServer(ip_address="127.0.0.1", port=0, verbose=False)
    server.start()
    host, port = server.get_host_and_port()
    env = {"AWS_ENDPOINT_URL": f"http://{host}:{port}", "AWS_ACCESS_KEY_ID": "test",
           "AWS_SECRET_ACCESS_KEY": "test", "AWS_DEFAULT_REGION": "us-east-1"}
    mp = pytest.MonkeyPatch()
    for k, v in env.items():
        mp.setenv(k, v)   # worker processes inherit these
    boto3.client("s3").create_bucket(Bucket="bucket")
    s3fs.S3FileSystem.clear_instance_cache()
    yield s3fs.S3FileSystem()
    mp.undo()
    server.stop()


def local_shards(root):
    return {p.name: p.read_bytes() for p in sorted((root / "shards").glob("*.tar"))}


def remote_shards(fs, prefix):
    return {p.rsplit("/", 1)[-1]: fs.cat_file(p) for p in sorted(fs.ls(f"{prefix}/shards"))}


def test_s3_build_equals_local_build_and_streams_back(s3, tmp_path):
    build(parse_recipe(tiny_recipe()), tmp_path / "local", progress=False)
    build(parse_recipe(tiny_recipe(executor={"workers": 2})), "s3://bucket/ds", progress=False)
    assert remote_shards(s3, "bucket/ds") == local_shards(tmp_path / "local")
    assert not [p for p in s3.ls("bucket/ds/shards") if not p.endswith(".tar")]
    keys = sorted(item["key"] for item in open_dataset("s3://bucket/ds", modalities=["rgb"]))
    manifest = json.loads(s3.cat_file("bucket/ds/manifest.json"))
    assert keys == sorted(k for s in manifest["shards"] for k in s["keys"])
    assert verify_dataset("s3://bucket/ds").ok


def test_s3_build_resumes_only_unfinished_tasks(s3):
    recipe = parse_recipe(tiny_recipe(seed=3))
    build(recipe, "s3://bucket/resume", progress=False)
    clean = remote_shards(s3, "bucket/resume")
    s3.rm_file("bucket/resume/_progress/train-00000.json")
    summary = build(recipe, "s3://bucket/resume", progress=False)
    assert summary.tasks_run == 1 and summary.tasks_skipped >= 1
    assert remote_shards(s3, "bucket/resume") == clean
