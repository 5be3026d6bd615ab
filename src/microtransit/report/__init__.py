"""Report: paper-style tables, figures, maps and one HTML report."""
