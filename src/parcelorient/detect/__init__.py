"""Parcel detectors behind one interface."""
