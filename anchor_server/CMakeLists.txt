# anchor_server
