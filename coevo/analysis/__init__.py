"""Analysis across runs: the report page (``coevo report``)."""
