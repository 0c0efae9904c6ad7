"""The serial hardware backend (optional extra ``serial``)."""
