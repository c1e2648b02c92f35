this is not XML at all
{"robot": "two_link"}
