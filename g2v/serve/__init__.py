"""`g2v serve`: a local HTTP service that answers an utterance with motion, for live agents and robots.

    motion.py   MotionService: the models of one run loaded once; checks an utterance, answers with a BVH or
                with rotations (no web framework in here)
    schemas.py  the request and response bodies (pydantic), which are also the OpenAPI docs
    http.py     what every request goes through: the body-size limit, BVH-or-JSON negotiation, one-line errors
    app.py      the FastAPI application: /generate, /health, /skeleton (and /docs from FastAPI)
    server.py   choosing the run's models and running uvicorn; what `g2v serve` calls
"""
