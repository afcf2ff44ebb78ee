"""paper: Section IV of the paper reproduced (``python -m ftsm_fast reproduce``)."""
