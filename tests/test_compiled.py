"""The numba cache stamp of ``rodsim.methods.compiled``: an edit of any kernel module of a
folder invalidates every kernel of that folder (a caller inlines its siblings' helpers),
an edit of a module without compiled functions invalidates none."""

from __future__ import annotations

import os

from rodsim.methods import compiled


def _touch(path, text):
    path.write_text(text)
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000))


def test_the_stamp_covers_the_kernel_modules_of_the_folder_only(tmp_path):
    helper, caller, stepper = (tmp_path / name for name in ("helper.py", "caller.py",
                                                            "stepper.py"))
    _touch(helper, "@kernel\ndef helper(x):\n    return x + 1\n")
    _touch(caller, "@kernel\ndef caller(x):\n    return helper(x)\n")
    _touch(stepper, "class Stepper:\n    pass\n")
    first = compiled.source_stamp(str(caller))
    assert compiled.source_stamp(str(helper)) == first  # one stamp for the folder
    _touch(stepper, "class Stepper:\n    '''Edited.'''\n")
    assert compiled.source_stamp(str(caller)) == first
    _touch(helper, "@kernel\ndef helper(x):\n    return x + 2\n")
    assert compiled.source_stamp(str(caller)) != first


def test_kernels_under_methods_use_the_folder_stamp():
    if not compiled.HAVE_NUMBA:
        return
    from rodsim.methods.chain.series import horner

    locator = horner._cache._impl._locator  # numba internals: this test pins them
    assert isinstance(locator, compiled.FolderStampLocator)
    assert locator.get_source_stamp() == compiled.source_stamp(horner.py_func.__code__.co_filename)
