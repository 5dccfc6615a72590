"""``armcal certificate``: one page a lab can sign for one calibration file
(``docs/certificate.md``)."""
