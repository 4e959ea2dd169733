"""maac_sb3.common.machine: the CPU a manifest or a results file names tells apart machines that share a name."""

from maac_sb3.common import machine as M

ZEN2 = {"model name": "AMD EPYC", "cpu family": "23", "model": "49", "flags": "fpu sse2 avx avx2 fma"}
ZEN5 = {"model name": "AMD EPYC", "cpu family": "26", "model": "2", "flags": "avx2 avx512f avx512vl avx512_bf16"}


def test_cpu_name_tells_apart_two_cpus_of_one_model_name(monkeypatch):
    monkeypatch.setattr(M, "_cpuinfo", lambda: ZEN2)
    zen2 = M.cpu_name()
    assert zen2 == "AMD EPYC (family 23 model 49, AVX2)"
    assert M.bf16_hardware().startswith("none")
    monkeypatch.setattr(M, "_cpuinfo", lambda: ZEN5)
    assert M.cpu_name() == "AMD EPYC (family 26 model 2, AVX-512, avx512_bf16)" != zen2
    assert M.bf16_hardware() == "avx512_bf16" and M.machine(torch=False)["cpu"] == M.cpu_name()
    assert M.has_bf16_matmul.__wrapped__()  # the cached function, read again
    monkeypatch.setattr(M, "_cpuinfo", lambda: ZEN2)
    assert not M.has_bf16_matmul.__wrapped__()


def test_cpu_name_without_cpuinfo_falls_back_to_platform(monkeypatch):
    monkeypatch.setattr(M, "_cpuinfo", lambda: {})
    assert M.cpu_name() and M.bf16_hardware() == "unknown" and not M.has_bf16_matmul.__wrapped__()
    assert not M.mkl_off_its_fast_path.__wrapped__()


def test_mkl_is_off_its_fast_path_on_a_non_intel_cpu_with_avx512(monkeypatch):
    """Where MAAC moves float32 matmuls to oneDNN: an AVX-512 CPU that is not Intel's; not an AVX2 one (not
    measured) and not Intel's (MKL's own)."""
    for fields, off in ((ZEN5, False), ({**ZEN5, "vendor_id": "AuthenticAMD"}, True),
                        ({**ZEN2, "vendor_id": "AuthenticAMD"}, False), ({**ZEN5, "vendor_id": "GenuineIntel"}, False)):
        monkeypatch.setattr(M, "_cpuinfo", lambda fields=fields: fields)
        assert M.mkl_off_its_fast_path.__wrapped__() is off


def test_cpuinfo_reads_the_first_processor():
    info = M._cpuinfo()
    assert not info or "processor" in info


def test_command_line_reruns_as_written(monkeypatch):
    """A results file's command, quoted where an argument needs it: split as a shell would, it gives back the run's
    arguments."""
    import shlex

    monkeypatch.setattr(M.sys, "argv", ["benchmarks/x.py", "--name", "a b", "--rates", "100"])
    line = M.command_line("benchmarks/x.py")
    assert line == "python benchmarks/x.py --name 'a b' --rates 100"
    assert shlex.split(line)[2:] == ["--name", "a b", "--rates", "100"]
    assert M.command_line("-m", "maac_sb3.evaluate", argv=[]) == "python -m maac_sb3.evaluate"
