"""beatguard front ends: the command line, the zenoh service and client, and the JSON of requests and replies."""
