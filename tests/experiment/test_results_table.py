"""``python -m drake_vic.experiment.results_table``: bad input is one line, no traceback."""

from drake_vic.experiment.results_table import main


def test_no_folder_or_a_folder_without_a_run_is_one_line(tmp_path, capsys):
    assert main([]) == 2
    assert capsys.readouterr().err.startswith("usage: ")
    assert main([str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err == f"error: {tmp_path}: no summary.json (expected a folder written by drake-vic run)\n"
