"""Demand: requests, synthetic histories, ridership scaling, driver response times."""
