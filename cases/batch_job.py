"""The script yade-batch runs for each table line (``yade -x cases/batch_job.py``): see cases/batch.py."""

import sys

from cases.batch import job_main

sys.exit(job_main())
