"""What a run leaves behind: files, reports, plots and exports."""
