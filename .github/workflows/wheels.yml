# Wheels for Linux (x86_64, aarch64: manylinux2014), macOS (x86_64, arm64) and
# Windows (AMD64), one cp311-abi3 wheel each (every CPython from 3.11), built,
# repaired and tested by cibuildwheel (its settings: pyproject.toml,
# [tool.cibuildwheel]); the sdist, checked to install without a C compiler.
# Tags v* publish to PyPI (trusted publishing: configure the project's
# publisher for this workflow and the `pypi` environment first).
name: wheels

on:
  push:
    branches: [main]
    tags: ["v*"]
  pull_request:
  workflow_dispatch:

jobs:
  wheels:
    name: wheel ${{ matrix.os }}
    runs-on: ${{ matrix.os }}
    strategy:
      fail-fast: false
      matrix:
        # native runners for every architecture (no emulation)
        os: [ubuntu-24.04, ubuntu-24.04-arm, macos-13, macos-14, windows-2022]
    steps:
      - uses: actions/checkout@v4
      - uses: pypa/cibuildwheel@v4.3.5
        env:
          # each runner builds its own architecture
          CIBW_ARCHS_LINUX: auto
          CIBW_ARCHS_MACOS: auto
      - uses: actions/upload-artifact@v4
        with:
          name: wheel-${{ matrix.os }}
          path: wheelhouse/*.whl

  sdist:
    runs-on: ubuntu-24.04
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: build the sdist
        run: pipx run build --sdist --outdir dist
      - name: install it without a C compiler, run it on the numpy fallback
        run: |
          python -m venv /tmp/nocc
          CC=/nonexistent/cc /tmp/nocc/bin/pip install dist/*.tar.gz
          cd /tmp
          /tmp/nocc/bin/animbake --version | tee /tmp/version.txt
          grep -q "kernels: numpy" /tmp/version.txt
          /tmp/nocc/bin/animbake info --json "$GITHUB_WORKSPACE/samples/Fox.glb" > /dev/null
      - uses: actions/upload-artifact@v4
        with:
          name: sdist
          path: dist/*.tar.gz

  publish:
    if: startsWith(github.ref, 'refs/tags/v')
    needs: [wheels, sdist]
    runs-on: ubuntu-24.04
    environment: pypi
    permissions:
      id-token: write
    steps:
      - uses: actions/download-artifact@v4
        with:
          path: dist
          merge-multiple: true
      - uses: pypa/gh-action-pypi-publish@release/v1
