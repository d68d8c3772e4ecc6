"""The HTTP face of the service: the FastAPI app and its middleware (:mod:`.app`), the
routes by resource (:mod:`.routes`), the key check (:mod:`.deps`), refusals in the user's
words (:mod:`.refusal`), the lab designer page and the offline docs (:mod:`.pages`,
``static/``) and the supervised uvicorn server (:mod:`.serving`)."""
