"""io.files: atomic replacement and cutting a log back; the trajectory writers replace atomically."""

import os

import numpy as np
import pytest

from omnivo.io import files
from omnivo.errors import InputError
from omnivo.io.files import read_cut_log, temporary_path, truncate, write_bytes_atomic, write_text_atomic
from omnivo.io.trajectory import read_tum, write_kitti, write_tum


class TestWriteTextAtomic:
    def test_replaces_by_rename(self, tmp_path):
        path = tmp_path / "a.txt"
        path.write_text("old\n")
        reader = open(path)  # a reader of the old file keeps reading the whole old file
        inode = os.stat(path).st_ino
        write_text_atomic(path, "new\n")
        assert path.read_text() == "new\n" and reader.read() == "old\n"
        assert os.stat(path).st_ino != inode  # a new file renamed over the old one, not rewritten
        assert not temporary_path(path).exists()
        reader.close()

    def test_failed_write_keeps_the_old_file(self, tmp_path, monkeypatch):
        path = tmp_path / "a.txt"
        path.write_text("old\n")

        def crash(src, dst):
            raise OSError("killed before the rename")

        monkeypatch.setattr(files.os, "replace", crash)
        with pytest.raises(OSError):
            write_text_atomic(path, "new\n")
        assert path.read_text() == "old\n"

    def test_bytes(self, tmp_path):
        write_bytes_atomic(tmp_path / "b", b"\x00\x01")
        assert (tmp_path / "b").read_bytes() == b"\x00\x01"


class TestTruncate:
    def test_cuts_back(self, tmp_path):
        path = tmp_path / "log"
        path.write_text("line 1\nline 2\n")
        truncate(path, 7)
        assert path.read_text() == "line 1\n"

    def test_missing_file_created_empty(self, tmp_path):
        truncate(tmp_path / "none", 0)
        assert (tmp_path / "none").read_bytes() == b""


class TestReadCutLog:
    def test_reads_the_records_up_to_the_size_and_cuts_the_rest(self, tmp_path):
        path = tmp_path / "log.jsonl"
        kept = '[1, 2]\n[3, 4]\n'
        path.write_text(kept + '[5, 6]\n{"half": ')  # a line after the saved state, and a torn one
        records = read_cut_log(path, len(kept), lambda r: sum(r), "test", "test record")
        assert records == [3, 7]
        assert path.read_text() == kept

    def test_a_missing_or_short_log_is_named(self, tmp_path):
        with pytest.raises(InputError, match=r"missing\.jsonl: the chain log is missing or shorter .*\(4 bytes\)"):
            read_cut_log(tmp_path / "missing.jsonl", 4, list, "chain", "chain link")
        (tmp_path / "short.jsonl").write_text("[1]")
        with pytest.raises(InputError, match=r"short\.jsonl: the chain log is missing or shorter"):
            read_cut_log(tmp_path / "short.jsonl", 10, list, "chain", "chain link")

    def test_a_line_that_is_not_a_record_is_named(self, tmp_path):
        path = tmp_path / "log.jsonl"
        path.write_text('{"kind": "accepted"}\nnot json\n')
        with pytest.raises(InputError, match=r"log\.jsonl: line 2: not a loop log line"):
            read_cut_log(path, path.stat().st_size, dict, "loop", "loop log line")
        with pytest.raises(InputError, match=r"line 1: not a loop log line"):  # the parser's own error
            read_cut_log(path, len('{"kind": "accepted"}\n'), lambda r: r["query"], "loop", "loop log line")


class TestTrajectoryWritersAreAtomic:
    @pytest.mark.parametrize("writer", ["tum", "kitti"])
    def test_a_crash_before_the_rename_keeps_the_old_trajectory(self, tmp_path, monkeypatch, writer):
        path = tmp_path / "t.txt"
        poses = np.tile(np.eye(4), (3, 1, 1))
        poses[:, 0, 3] = [0.0, 1.0, 2.0]
        write_tum(path, [0.0, 0.1, 0.2], poses)
        before = path.read_bytes()

        def crash(src, dst):
            raise OSError("killed")

        monkeypatch.setattr(files.os, "replace", crash)
        with pytest.raises(OSError):
            if writer == "tum":
                write_tum(path, [0.0], poses[:1])
            else:
                write_kitti(path, poses[:1])
        assert path.read_bytes() == before
        assert len(read_tum(path)[0]) == 3
